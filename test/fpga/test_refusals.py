"""What the fpga backend refuses, and how it says so."""
import importlib.util

import numpy as np
import pytest
import torch

from fpga_helpers import TINY, needs_compiler, recorded_inputs
from quattro_ros.control.predictor import PredictorError
from quattro_ros.inference.fpga.layout import FpgaError, KernelDims


@needs_compiler
def test_library_for_other_dimensions_is_refused(tiny_model):
    from quattro_ros.inference.fpga.backend import FpgaBackend
    from quattro_ros.inference.fpga.build import build_cosim_library

    other = KernelDims(seq_len=11, d_model=32, n_head=2, d_ff=128, n_layers=2)
    lib = build_cosim_library(other)
    with pytest.raises(FpgaError) as exc:
        FpgaBackend(model=tiny_model, library=lib)
    msg = str(exc.value)
    assert "other dimensions" in msg and "(n_head: 4 vs 2; d_ff: 64 vs 128;" in msg  # only the differences
    assert "checkpoint seq_len 11, d_model 32, n_head 4, d_ff 64, n_layers 2" in msg  # and both shapes
    assert "kernel seq_len 11, d_model 32, n_head 2, d_ff 128, n_layers 2" in msg


@needs_compiler
def test_nan_output_is_a_predictor_error(tiny_model):
    import copy

    from quattro_ros.inference.fpga.backend import FpgaBackend

    broken = copy.deepcopy(tiny_model)
    with torch.no_grad():
        broken.layers[1].linear2.bias[3] = float("nan")
    backend = FpgaBackend(model=broken)
    with pytest.raises(PredictorError, match="non-finite"):
        backend.decode(recorded_inputs(broken, 1))
    with pytest.raises(PredictorError, match="non-finite"):
        backend.predict(np.zeros((6, 2)), np.zeros((2, 3)))
    assert backend.failures == 1
    backend.close()


def test_missing_pynq_package(tiny_model, monkeypatch):
    from quattro_ros.inference.fpga import transports as fpga_transports
    from quattro_ros.inference.fpga.backend import FpgaBackend

    real = importlib.util.find_spec
    monkeypatch.setattr(fpga_transports.importlib.util, "find_spec",
                        lambda name, *a: None if name == "pynq" else real(name, *a))
    with pytest.raises(FpgaError, match="PYNQ package, which is not installed"):
        FpgaBackend(model=tiny_model, fpga_transport="pynq", bitstream="/x.bit")


def test_missing_bitstream(tiny_model, monkeypatch, tmp_path):
    from quattro_ros.inference.fpga import transports as fpga_transports
    from quattro_ros.inference.fpga.backend import FpgaBackend

    real = importlib.util.find_spec
    monkeypatch.setattr(fpga_transports.importlib.util, "find_spec",
                        lambda name, *a: object() if name == "pynq" else real(name, *a))
    with pytest.raises(FpgaError, match="needs the 'bitstream' option"):
        FpgaBackend(model=tiny_model, transport="pynq")
    with pytest.raises(FpgaError, match="does not exist"):
        FpgaBackend(model=tiny_model, transport="pynq", bitstream=tmp_path / "missing.bit")


def test_missing_xrt(tiny_model, monkeypatch, tmp_path):
    from quattro_ros.inference.fpga import transports as fpga_transports
    from quattro_ros.inference.fpga.backend import FpgaBackend

    real = importlib.util.find_spec
    monkeypatch.setattr(fpga_transports.importlib.util, "find_spec",
                        lambda name, *a: None if name == "pyxrt" else real(name, *a))
    with pytest.raises(FpgaError, match="pyxrt, which is not installed"):
        FpgaBackend(model=tiny_model, transport="xrt", xclbin=tmp_path / "k.xclbin")


def test_unknown_transport(tiny_model):
    from quattro_ros.inference.fpga.backend import FpgaBackend

    with pytest.raises(FpgaError, match="unknown fpga_transport 'usb'"):
        FpgaBackend(model=tiny_model, transport="usb")


def test_no_compiler_is_a_clear_error(monkeypatch, tmp_path):
    from quattro_ros.inference.fpga import build as fpga_build

    monkeypatch.setenv("CXX", str(tmp_path / "no-such-g++"))
    monkeypatch.setattr(fpga_build.shutil, "which", lambda name: None)
    with pytest.raises(FpgaError, match="found none"):
        fpga_build.build_cosim_library(TINY, cache_dir=tmp_path)


def test_pre_norm_layers_are_refused():
    from quattro_ros.inference.fpga.layout import dims_from_model

    class Pre(torch.nn.Module):
        seq_len = 11

        def __init__(self):
            super().__init__()
            self.layers = torch.nn.ModuleList([torch.nn.TransformerEncoderLayer(32, 4, 64, batch_first=True,
                                                                                norm_first=True)])

    with pytest.raises(FpgaError, match="norm_first=True"):
        dims_from_model(Pre())


@needs_compiler
def test_build_goes_to_the_cache_env_dir_and_is_reused(monkeypatch, tmp_path):
    from quattro_ros.inference.fpga import build as fpga_build, transports as fpga_transports

    monkeypatch.setenv(fpga_build.CACHE_ENV, str(tmp_path / "cache"))
    lib = fpga_build.build_cosim_library(TINY)
    assert lib.is_file() and (tmp_path / "cache") in lib.parents
    assert (lib.parent / "quattro_config.h").is_file() and (lib.parent / "build_command.txt").is_file()
    mtime = lib.stat().st_mtime_ns
    assert fpga_build.build_cosim_library(TINY) == lib and lib.stat().st_mtime_ns == mtime
    t = fpga_transports.CosimTransport(TINY, library=lib)
    assert t.dims == TINY and t.compiled["number_type"] == "float"
