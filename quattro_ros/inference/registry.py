"""Gain-predictor backends by name, imported lazily.

Each entry is ``module:Class``; the module is imported only when that backend
is created, so a missing optional package (onnxruntime, an FPGA driver) breaks
only the backend that needs it. Every backend implements the ``GainPredictor``
protocol (``name``, ``predict(x_err, prompt_gains)``) plus ``info()`` and ``close()``.
"""
from __future__ import annotations

import importlib

from quattro_ros.control.predictor import PredictorError

BACKENDS: dict[str, str] = {
    "torch": "quattro_ros.inference.torch_backend:TorchBackend",
    "onnxruntime": "quattro_ros.inference.onnx_backend:OnnxBackend",
    "fpga": "quattro_ros.inference.fpga.backend:FpgaBackend",
}


class BackendError(PredictorError):
    """A backend could not be created (missing package, unloadable model, bad option)."""


class UnknownBackendError(BackendError, ValueError):
    """No backend of that name is registered."""


def list_backends() -> list[str]:
    return list(BACKENDS)


def backend_class(name: str):
    """The class registered as ``name`` (imports its module)."""
    if name not in BACKENDS:
        raise UnknownBackendError(f"unknown inference backend '{name}'; available: {', '.join(BACKENDS)}")
    module_name, _, attr = BACKENDS[name].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise BackendError(f"inference backend '{name}' is unavailable: cannot import {module_name} ({exc})") from exc
    try:
        return getattr(module, attr)
    except AttributeError as exc:
        raise BackendError(f"inference backend '{name}': {module_name} has no {attr}") from exc


def create_backend(name: str, model_path, expect: dict | None = None, **options):
    """Create backend ``name`` for the checkpoint at ``model_path``.

    ``expect`` (system, horizon, prompt_len, n, m) is checked against the
    checkpoint's model card; ``options`` go to the backend (e.g. ``threads``, ``device``).
    """
    cls = backend_class(name)
    return cls(model_path, expect=expect, **options)
