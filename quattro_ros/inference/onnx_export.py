"""``quattro export-onnx``: a checkpoint (normalization included) to ONNX, checked against torch.

The graph maps raw ``x_err [1, T+1, n]`` and raw ``prompt_gains [1, p, token_dim]``
to raw ``gains [1, T-p, token_dim]`` (time order). After export, ONNX Runtime
and torch are compared on random inputs drawn from the training normalizer;
the export fails loudly if they differ by more than ``tol`` (1e-5) in
normalized gain units (error / training std of each gain entry). A sidecar
``<file>.json`` records the checkpoint's weight hash so stale exports are detected.
"""
from __future__ import annotations

import contextlib
import io
import json
import logging
import time
import warnings
from pathlib import Path

import numpy as np

INPUT_NAMES = ("x_err", "prompt_gains")
OUTPUT_NAME = "gains"
ONNX_NAME = "model.onnx"
OPSET = 18
DEFAULT_TOL = 1e-5


class ExportError(RuntimeError):
    """Export failed, or ONNX Runtime disagrees with torch beyond the tolerance."""


def default_onnx_path(model_path) -> Path:
    from quattro_ros.network.checkpoint import resolve_paths

    weights, _ = resolve_paths(model_path)
    return weights.with_name(ONNX_NAME)


def sidecar(onnx_path) -> Path:
    onnx_path = Path(onnx_path)
    return onnx_path.with_name(onnx_path.name + ".json")


def cache_path(card: dict) -> Path | None:
    """Where an export of these weights goes when the checkpoint folder is read-only."""
    sha = card.get("weights_sha256")
    if not sha:
        return None
    import os

    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return root / "quattro_ros" / "onnx" / f"{sha[:32]}.onnx"


def is_current(onnx_path, card: dict) -> bool:
    """True when ``onnx_path`` exists and was exported from the weights the card describes."""
    onnx_path = Path(onnx_path)
    if not onnx_path.is_file() or not sidecar(onnx_path).is_file():
        return False
    try:
        meta = json.loads(sidecar(onnx_path).read_text())
    except (OSError, json.JSONDecodeError):
        return False
    return meta.get("weights_sha256") == card.get("weights_sha256") and meta.get("check_passed") is True


def session_options(threads: int = 1):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = max(1, int(threads))
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3
    return so


def _export_graph(wrapper, args, path: Path, quiet: bool) -> str:
    import torch

    kwargs = dict(input_names=list(INPUT_NAMES), output_names=[OUTPUT_NAME], opset_version=OPSET)
    sink = io.StringIO()
    redirect = (contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink)) if quiet else ()
    errors = []
    for dynamo in (True, False):
        try:
            with contextlib.ExitStack() as stack, warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for r in redirect:
                    stack.enter_context(r)
                if dynamo:
                    logging.getLogger("torch.onnx").setLevel(logging.ERROR)
                    torch.onnx.export(wrapper, args, str(path), dynamo=True, external_data=False, verbose=False,
                                      **kwargs)
                else:
                    torch.onnx.export(wrapper, args, str(path), dynamo=False, **kwargs)
            return "dynamo" if dynamo else "torchscript"
        except Exception as exc:  # try the other exporter, then give up with both reasons
            errors.append(f"{'dynamo' if dynamo else 'torchscript'} exporter: {type(exc).__name__}: {exc}")
    raise ExportError("ONNX export failed:\n  " + "\n  ".join(errors))


def export_onnx(model_path, out=None, tol: float = DEFAULT_TOL, n_checks: int = 8, threads: int = 1,
                seed: int = 0, quiet: bool = True, model=None, card: dict | None = None) -> dict:
    """Export the checkpoint at ``model_path`` to ONNX and check it; returns a report dict.

    Raises ``ExportError`` if ONNX Runtime and torch differ by more than ``tol``.
    """
    import onnxruntime as ort
    import torch

    from quattro_ros.network.checkpoint import load_checkpoint
    from quattro_ros.network.model import RawGainModel

    if model is None:
        model, card = load_checkpoint(model_path)
    card = card or {}
    out = Path(out) if out is not None else default_onnx_path(model_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    model = model.cpu().eval()
    wrapper = RawGainModel(model).eval()
    T, p, n, td = model.horizon, model.prompt_len, model.n, model.token_dim
    gen = torch.Generator().manual_seed(seed)

    def draw():
        return model.random_inputs(gen)

    example = draw()
    tmp = out.with_name(out.name + ".tmp")
    t0 = time.monotonic()
    with torch.no_grad():
        exporter = _export_graph(wrapper, example, tmp, quiet)
    export_s = time.monotonic() - t0

    sess = ort.InferenceSession(str(tmp), sess_options=session_options(threads), providers=["CPUExecutionProvider"])
    worst_norm, worst_raw = 0.0, 0.0
    for i in range(max(1, n_checks)):
        x, g = example if i == 0 else draw()
        with torch.inference_mode():
            ref = wrapper(x, g).numpy().astype(np.float64)
        got = sess.run([OUTPUT_NAME], {INPUT_NAMES[0]: x.numpy(), INPUT_NAMES[1]: g.numpy()})[0].astype(np.float64)
        if got.shape != ref.shape or not np.isfinite(got).all():
            raise ExportError(f"ONNX Runtime returned shape {got.shape} (finite: {np.isfinite(got).all()}), "
                              f"torch {ref.shape}")
        err = np.abs(got - ref)
        worst_raw = max(worst_raw, float(err.max()))
        worst_norm = max(worst_norm, model.normalized_gap(torch.from_numpy(got), torch.from_numpy(ref)))
    del sess
    report = dict(onnx=str(out), exporter=exporter, opset=OPSET, export_s=round(export_s, 2), checks=n_checks,
                  max_abs_err_normalized=worst_norm, max_abs_err_raw=worst_raw, tol=tol,
                  check_passed=worst_norm <= tol, weights_sha256=card.get("weights_sha256"),
                  onnxruntime=ort.__version__, torch=torch.__version__,
                  inputs={INPUT_NAMES[0]: [1, T + 1, n], INPUT_NAMES[1]: [1, p, td]},
                  outputs={OUTPUT_NAME: [1, T - p, td]})
    if not report["check_passed"]:
        tmp.unlink(missing_ok=True)
        raise ExportError(f"ONNX Runtime disagrees with torch: max abs error {worst_norm:.3g} (normalized units; "
                          f"{worst_raw:.3g} raw) > tolerance {tol:g}; {out} not written")
    tmp.replace(out)
    sidecar(out).write_text(json.dumps(report, indent=2) + "\n")
    return report
