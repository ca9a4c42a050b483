"""The ``fpga`` gain predictor: the decoder layers on the HLS kernel, the rest on the CPU.

Split (the contract of ``GainTransformer``):

    CPU   normalize -> tokens(x_err_n, prompt_n)          h [1, L, d]
    FPGA  decode(h): the post-norm layers under the causal mask
    CPU   project(h) -> denormalize                        gains [T-p, m*(1+n)]

The decoder runs on a *transport* (``transports``): ``cosim`` (the HLS
C++ compiled with g++ and called through ctypes: the kernel's arithmetic,
simulated on the CPU), ``pynq`` or ``xrt`` (a board), or ``emulate`` (the
ap_fixed C simulation's arithmetic re-done bit for bit in numpy/numba, for
long closed-loop sweeps; ``emulation``).
"""
from __future__ import annotations

import numpy as np

from quattro_ros.control.predictor import PredictorError
from quattro_ros.inference.base import PredictorBase, load_model
from quattro_ros.inference.fpga.layout import FpgaError, dims_from_model, flatten_weights
from quattro_ros.inference.fpga.params import DEFAULT_FIXED
from quattro_ros.inference.fpga.transports import TRANSPORTS


class FpgaBackend(PredictorBase):
    """``GainPredictor`` whose decoder layers run on the HLS kernel.

    ``FpgaBackend(model_path, expect=None, transport="cosim", **options)``

    Options (all keywords):
      fpga_transport   alias of ``transport`` (the ROS parameter's name)
      model            an in-memory ``GainTransformer`` instead of ``model_path``
      number_type      "float" (default) or "fixed": the kernel's arithmetic
      fixed_width, fixed_int_bits   W and I of ap_fixed<W, I> (default ``params.DEFAULT_FIXED``, as the node's)
      threads          torch intra-op threads for the CPU part (default 1)
      cosim:  par, par_out (the kernel's parallelism: par input columns times
              par_out outputs per cycle in every linear layer; default 16 x 1),
              cache_dir (default $QUATTRO_HLS_CACHE or ~/.cache/quattro_ros/hls),
              library (a prebuilt libquattro_decoder.so; its dimensions are checked)
      pynq:   bitstream (.bit with .hwh beside it), kernel_config (the
              quattro_config.h the bitstream was built from; default: beside
              the bitstream; required), ip_name, timeout_s, register_offsets
      xrt:    xclbin, kernel_config (as for pynq), device_index, kernel_name
    Each transport takes the options it names (``transports``); an
    option no transport knows is refused.
    """

    name = "fpga"

    def __init__(self, model_path=None, expect: dict | None = None, transport: str = "cosim", *,
                 fpga_transport: str | None = None, model=None, number_type: str = "float",
                 fixed_width: int = DEFAULT_FIXED[0], fixed_int_bits: int = DEFAULT_FIXED[1], threads: int = 1,
                 **transport_options):
        import torch

        self._torch = torch
        transport = fpga_transport or transport
        if transport not in TRANSPORTS:
            raise FpgaError(f"fpga backend: unknown fpga_transport '{transport}'; choose from {', '.join(TRANSPORTS)}")
        known = {k for cls in TRANSPORTS.values() for k in cls.options}
        unknown = sorted(set(transport_options) - known)
        if unknown:
            raise FpgaError(f"fpga backend: unknown option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        cls = TRANSPORTS[transport]
        if threads and threads > 0:
            torch.set_num_threads(int(threads))
        model, self.card = load_model("fpga", model_path, model, expect, FpgaError)
        self.model_path = str(model_path) if model_path is not None else None
        self.model = model.cpu()
        self.kernel_dims = dims_from_model(self.model)
        self.number_type = number_type
        width, ibits = (int(fixed_width), int(fixed_int_bits)) if number_type == "fixed" else (None, None)
        own = {k: v for k, v in transport_options.items() if k in cls.options}
        self.transport = cls(self.kernel_dims, number_type=number_type, width=width, int_bits=ibits, **own)
        self.transport.load_weights(flatten_weights(self.model, self.kernel_dims))

        self._setup_dims(model.n, model.m, model.horizon, model.prompt_len)
        self._xt = torch.from_numpy(self._x)
        self._pt = torch.from_numpy(self._p)

    # ------------------------------------------------------------------ the split
    def decode(self, h: np.ndarray) -> np.ndarray:
        """The kernel's part alone: tokens h [B, L, d] -> [B, L, d] (float32)."""
        out = self.transport.decode(np.asarray(h, dtype=np.float32))
        if not np.isfinite(out).all():
            bad = int((~np.isfinite(out)).sum())
            raise PredictorError(f"fpga backend ({self.transport.name}): the decoder returned {bad} non-finite "
                                 f"values out of {out.size}")
        return out

    def _run(self) -> np.ndarray:
        torch, m = self._torch, self.model
        with torch.inference_mode():
            h = m.tokens(m.normalize_states(self._xt), m.normalize_gains(self._pt))
            d = torch.from_numpy(self.decode(h.numpy()))
            out = m.denormalize_gains(m.project(d))
        return out[0].numpy()

    def info(self) -> dict:
        return dict(backend=self.name, model=self.model_path, system=self.card.get("system"), **self.dims(),
                    number_type=self.number_type, kernel=self.kernel_dims.as_dict(),
                    transport=self.transport.info(), calls=self.calls, failures=self.failures)

    def close(self) -> None:
        if getattr(self, "transport", None) is not None:
            self.transport.close()
            self.transport = None
