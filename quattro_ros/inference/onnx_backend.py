"""ONNX Runtime gain predictor (CPU execution provider).

Loads ``model.onnx`` beside the checkpoint; if it is missing or was exported
from other weights, exports it first (needs torch, takes seconds), into the
checkpoint folder or, when that is read-only, into
``$XDG_CACHE_HOME/quattro_ros/onnx/<weights sha256>.onnx``. Inputs and output are
bound once to preallocated numpy buffers (I/O binding), so a call copies the
inputs in, runs, and copies the result out.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from quattro_ros.control.predictor import PredictorError
from quattro_ros.inference.base import PredictorBase


class OnnxBackend(PredictorBase):
    """``GainPredictor`` on ONNX Runtime. Options: ``threads`` (intra-op, default 1), ``onnx_path``,
    ``export_if_missing`` (default True)."""

    name = "onnxruntime"

    def __init__(self, model_path, expect: dict | None = None, threads: int = 1, onnx_path=None,
                 export_if_missing: bool = True, providers=None):
        try:
            import onnxruntime as ort
        except ImportError as exc:
            raise PredictorError(f"onnxruntime backend: the onnxruntime package is not installed ({exc})") from exc
        from quattro_ros.inference import onnx_export
        from quattro_ros.network.checkpoint import CheckpointError, check_expectations, read_card

        model_path = Path(model_path)
        if model_path.suffix == ".onnx":
            onnx_path, model_path = model_path, model_path.parent
        try:
            self.card = read_card(model_path)
            check_expectations(self.card, expect, where=f"checkpoint {model_path}")
        except CheckpointError as exc:
            raise PredictorError(str(exc)) from exc
        self.model_path = str(model_path)
        self.onnx_path = Path(onnx_path) if onnx_path else onnx_export.default_onnx_path(model_path)
        self.exported_now = False
        if not onnx_path and not onnx_export.is_current(self.onnx_path, self.card):
            cached = onnx_export.cache_path(self.card)
            if cached is not None and onnx_export.is_current(cached, self.card):
                self.onnx_path = cached
        if not onnx_export.is_current(self.onnx_path, self.card):
            if not export_if_missing:
                raise PredictorError(f"onnxruntime backend: no current ONNX export at {self.onnx_path}; "
                                     f"run `quattro export-onnx --model {model_path}`")
            targets = [self.onnx_path]
            if not onnx_path and onnx_export.cache_path(self.card) is not None:
                targets.append(onnx_export.cache_path(self.card))  # checkpoint folder read-only (installed share/)
            errors = []
            for target in targets:
                try:
                    onnx_export.export_onnx(model_path, target, threads=threads)
                except OSError as exc:
                    errors.append(f"{target}: {exc}")
                    continue
                except (CheckpointError, onnx_export.ExportError, ImportError) as exc:
                    raise PredictorError(f"onnxruntime backend: exporting {model_path} failed: {exc}") from exc
                self.onnx_path, self.exported_now = Path(target), True
                break
            else:
                raise PredictorError(f"onnxruntime backend: cannot write an ONNX export: {'; '.join(errors)}")

        self.threads = max(1, int(threads))
        self.providers = list(providers or ["CPUExecutionProvider"])
        self.session = ort.InferenceSession(str(self.onnx_path), sess_options=onnx_export.session_options(self.threads),
                                            providers=self.providers)
        a = self.card["architecture"]
        self._setup_dims(a["n"], a["m"], a["horizon"], a["prompt_len"])
        names = [i.name for i in self.session.get_inputs()]
        if names != list(onnx_export.INPUT_NAMES):
            raise PredictorError(f"onnxruntime backend: {self.onnx_path} has inputs {names}, "
                                 f"expected {list(onnx_export.INPUT_NAMES)}")
        self._out = np.zeros((1, *self.out_shape), np.float32)
        self._binding = self.session.io_binding()
        for name, buf in zip(onnx_export.INPUT_NAMES, (self._x, self._p)):
            self._binding.bind_ortvalue_input(name, ort.OrtValue.ortvalue_from_numpy(buf))
        self._binding.bind_ortvalue_output(onnx_export.OUTPUT_NAME, ort.OrtValue.ortvalue_from_numpy(self._out))
        self._ort = ort
        self._run()  # warm up

    def _run(self) -> np.ndarray:
        self.session.run_with_iobinding(self._binding)
        return self._out[0]

    def info(self) -> dict:
        return dict(backend=self.name, model=self.model_path, onnx=str(self.onnx_path), device="cpu",
                    providers=self.session.get_providers() if self.session else None, threads=self.threads,
                    onnxruntime=self._ort.__version__, system=self.card.get("system"), **self.dims(),
                    exported_now=self.exported_now, calls=self.calls, failures=self.failures)

    def close(self) -> None:
        self._binding = None
        self.session = None
