"""PyTorch gain predictor (CPU by default, CUDA on request)."""
from __future__ import annotations


import numpy as np

from quattro_ros.control.predictor import PredictorError
from quattro_ros.inference.base import PredictorBase, load_model


class TorchBackend(PredictorBase):
    """``GainPredictor`` running a checkpoint with PyTorch.

    Options: ``device`` ("cpu" or "cuda[:i]"), ``threads`` (intra-op threads,
    default 1; note that ``torch.set_num_threads`` is process-wide), ``jit``
    (trace + freeze with TorchScript, on by default: about 1.4-1.9x faster at
    batch 1 on CPU; kept only if it matches eager mode to 1e-5 on a random
    input, otherwise eager mode is used and ``info()['jit_error']`` says why).
    ``model`` may be given instead of a path (an in-memory ``GainTransformer``).
    """

    name = "torch"

    def __init__(self, model_path=None, expect: dict | None = None, device: str = "cpu", threads: int = 1,
                 jit: bool = True, model=None):
        import torch


        self._torch = torch
        dev = torch.device(device)
        if dev.type == "cuda" and not torch.cuda.is_available():
            raise PredictorError(f"torch backend: device '{device}' requested but CUDA is not available "
                                 f"(torch {torch.__version__})")
        if dev.type not in ("cpu", "cuda"):
            raise PredictorError(f"torch backend: unsupported device '{device}' (use cpu or cuda)")
        self.threads = int(threads)
        if self.threads > 0:
            torch.set_num_threads(self.threads)
        model, self.card = load_model("torch", model_path, model, expect)
        self.model_path = str(model_path) if model_path is not None else None
        self.device = dev
        self.model = model.to(dev)

        # Preallocated inputs: on CPU the numpy buffers are views of the tensors.
        xt = torch.zeros(1, model.horizon + 1, model.n, dtype=torch.float32)
        pt = torch.zeros(1, model.prompt_len, model.token_dim, dtype=torch.float32)
        self._setup_dims(model.n, model.m, model.horizon, model.prompt_len, x_buf=xt.numpy(), p_buf=pt.numpy())
        self._xt_host, self._pt_host = xt, pt
        if dev.type == "cuda":
            self._xt, self._pt = xt.to(dev), pt.to(dev)
            self._xt_host, self._pt_host = xt.pin_memory(), pt.pin_memory()
            self._x, self._p = self._xt_host.numpy(), self._pt_host.numpy()
        else:
            self._xt, self._pt = xt, pt

        from quattro_ros.network.model import RawGainModel

        self._fn = RawGainModel(self.model).eval()
        self.jit, self.jit_error = False, None
        if jit:
            self._try_jit()
        with torch.inference_mode():  # warm up (first-call allocations, lazy init)
            self._fn(self._xt, self._pt)

    def _try_jit(self) -> None:
        import warnings

        torch = self._torch
        try:
            gen = torch.Generator().manual_seed(0)
            m = self.model
            x, p = (t.to(self.device) for t in m.cpu().random_inputs(gen))
            m.to(self.device)
            with torch.inference_mode(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # torch.jit is deprecated in favour of torch.compile; it still works
                traced = torch.jit.freeze(torch.jit.trace(self._fn, (self._xt, self._pt), check_trace=False).eval())
                for _ in range(2):  # the profiling executor optimizes on the second call
                    got = traced(x, p)
                ref = self._fn(x, p)
            err = m.normalized_gap(got, ref)
            if not err <= 1e-5:
                raise RuntimeError(f"traced model differs from eager by {err:.3g} (normalized units)")
        except Exception as exc:  # fall back to eager mode
            self.jit_error = f"{type(exc).__name__}: {exc}"
            return
        self._fn, self.jit = traced, True

    def _run(self) -> np.ndarray:
        torch = self._torch
        with torch.inference_mode():
            if self.device.type == "cuda":
                self._xt.copy_(self._xt_host, non_blocking=True)
                self._pt.copy_(self._pt_host, non_blocking=True)
            out = self._fn(self._xt, self._pt)
            return out[0].cpu().numpy()

    def info(self) -> dict:
        torch = self._torch
        return dict(backend=self.name, model=self.model_path, device=str(self.device),
                    threads=torch.get_num_threads(), jit=self.jit, jit_error=self.jit_error, torch=torch.__version__,
                    system=self.card.get("system"), **self.dims(), calls=self.calls, failures=self.failures)

    def close(self) -> None:
        self.model = None
        self._fn = None
