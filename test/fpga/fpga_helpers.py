"""Helpers of the FPGA-kernel tests, imported by name (``from fpga_helpers import ...``): a module
called ``conftest`` is ambiguous when several test folders each have one."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from quattro_ros.inference.fpga.layout import KernelDims

REPO = Path(__file__).resolve().parents[2]
TINY = KernelDims(seq_len=11, d_model=32, n_head=4, d_ff=64, n_layers=2)
N_RECORDED = 100

needs_compiler = pytest.mark.skipif(not (shutil.which("g++") or shutil.which("c++") or shutil.which("clang++")),
                                    reason="no C++ compiler for the cosim transport")


def ap_types_or_skip():
    """The ap_types folder for fixed-point builds, or skip the test saying why there is none."""
    from quattro_ros.inference.fpga.layout import FpgaError
    from quattro_ros.inference.fpga.build import ap_types_dir

    try:
        return ap_types_dir()
    except FpgaError as exc:
        pytest.skip(str(exc))


_BACKENDS: dict = {}


def float_backend(model):
    """One float cosim backend per model for the whole session."""
    from quattro_ros.inference.fpga.backend import FpgaBackend

    key = id(model)
    if key not in _BACKENDS:
        _BACKENDS[key] = FpgaBackend(model=model, transport="cosim")
    return _BACKENDS[key]


def recorded_inputs(model, count: int = N_RECORDED, seed: int = 123) -> np.ndarray:
    from quattro_ros.inference.fpga.export import sample_decoder_inputs

    return sample_decoder_inputs(model, count, seed)


# A small shape for the slow (ap_fixed C-simulation) and build tests.
