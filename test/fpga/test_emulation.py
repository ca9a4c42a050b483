"""The 'emulate' transport reproduces the ap_fixed C simulation bit for bit."""
import ctypes
import ctypes.util

import numpy as np
import pytest

from fpga_helpers import ap_types_or_skip, needs_compiler, recorded_inputs


WIDTHS = [(4, 2), (8, 4), (12, 5), (16, 6), (24, 10), (32, 12)]


def _pair(model, width, int_bits):
    from quattro_ros.inference.fpga.backend import FpgaBackend

    cosim = FpgaBackend(model=model, number_type="fixed", fixed_width=width, fixed_int_bits=int_bits)
    emu = FpgaBackend(model=model, number_type="fixed", fixed_width=width, fixed_int_bits=int_bits,
                      transport="emulate")
    return cosim, emu


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


@needs_compiler
@pytest.mark.parametrize("width,int_bits", WIDTHS)
def test_emulation_is_bit_identical_to_the_c_simulation(tiny_model, width, int_bits):
    ap_types_or_skip()
    h = recorded_inputs(tiny_model, 6)
    h[4:] *= 8.0  # saturating inputs
    cosim, emu = _pair(tiny_model, width, int_bits)
    want, got = cosim.decode(h), emu.decode(h)
    assert np.array_equal(_bits(got), _bits(want)), f"max difference {np.abs(got - want).max()}"
    # The whole predictor (CPU tokens and head around the decoder) too.
    x, p = np.random.default_rng(1).normal(size=(6, 2)), np.random.default_rng(2).normal(size=(2, 3))
    assert np.array_equal(cosim.predict(x, p), emu.predict(x, p))
    assert emu.info()["transport"]["emulation"] is True
    cosim.close(), emu.close()


@needs_compiler
def test_int64_matmul_path_is_bit_identical_too(tiny_model, monkeypatch):
    """The exact-integer fallback (taken when the float64 bound fails) gives the same bits."""
    from quattro_ros.inference.fpga import emulation as fpga_emulation

    ap_types_or_skip()
    h = recorded_inputs(tiny_model, 3)
    cosim, emu = _pair(tiny_model, 16, 6)
    monkeypatch.setattr(fpga_emulation, "_EXACT_F64", 1.0)  # every matmul fails the float64 bound
    got = emu.decode(h)
    assert emu.transport.emulator.paths["int64"] > 0 and emu.transport.emulator.paths["float64"] == 0
    assert np.array_equal(_bits(got), _bits(cosim.decode(h)))


def test_rounding_helpers_agree_with_each_other():
    """accum_t -> data_t: the float64 path (rint) and the integer path round half to even alike."""
    from quattro_ros.inference.fpga.emulation import FixedPointEmulator, _rne_sat
    from quattro_ros.inference.fpga.layout import KernelDims

    emu = FixedPointEmulator(KernelDims(11, 32, 4, 64, 2), 8, 4)
    acc = np.concatenate([np.arange(-300, 300), [8, 24, -8, -24, 4088, 4096, -4104, 10 ** 6, -10 ** 6]])
    by_int = emu._round_int(acc.astype(np.int64))
    by_float = np.clip(np.rint(acc * 2.0 ** -4), emu.lo, emu.hi)
    np.testing.assert_array_equal(by_int, by_float)
    by_object = emu._round_int(acc.astype(np.int64).astype(object))
    np.testing.assert_array_equal(by_object, by_float)
    assert [_rne_sat(t, -8.0, 7.0) for t in (0.5, 1.5, 2.5, -0.5, -1.5, 7.5, -8.5, 2.4999)] == \
        [0.0, 2.0, 2.0, -0.0, -2.0, 7.0, -8.0, 2.0]
    # Wrap to 2W+8 = 24 bits, signed.
    assert list(emu._wrap(np.array([2 ** 23, -(2 ** 23) - 1, 5], dtype=np.int64))) == [-(2 ** 23), 2 ** 23 - 1, 5]


def test_emulated_exp_is_the_c_library_expf():
    """The softmax's exp: the emulation's _expf gives the C library's expf, which the C simulation calls."""
    from quattro_ros.inference.fpga.emulation import _expf

    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    libm.expf.restype, libm.expf.argtypes = ctypes.c_float, [ctypes.c_float]
    xs = np.random.default_rng(0).uniform(-40, 0, 3000).astype(np.float32)
    want = np.array([libm.expf(float(v)) for v in xs], dtype=np.float32)
    got = np.array([_expf(v) for v in xs], dtype=np.float32)
    assert np.array_equal(_bits(got), _bits(want))


def test_emulation_refuses_what_it_does_not_model(tiny_model):
    from quattro_ros.inference.fpga.backend import FpgaBackend
    from quattro_ros.inference.fpga.layout import FpgaError

    with pytest.raises(FpgaError, match="ap_fixed kernel only"):
        FpgaBackend(model=tiny_model, transport="emulate")
    with pytest.raises(FpgaError, match="W <= 32"):
        FpgaBackend(model=tiny_model, transport="emulate", number_type="fixed", fixed_width=40, fixed_int_bits=12)
    emu = FpgaBackend(model=tiny_model, transport="emulate", number_type="fixed", fixed_width=16, fixed_int_bits=6)
    h = recorded_inputs(tiny_model, 1)
    h[0, 0, 0] = np.nan
    with pytest.raises(FpgaError, match="non-finite"):
        emu.decode(h)


@needs_compiler
def test_emulation_is_bit_identical_at_a_shipped_sequence_length(system_model):
    """The shipped models' sequences (61, 101 tokens) take the kernel's two-rows-per-cycle weighted sum
    (decoder_config::row_par), which the tiny model's 11 tokens do not."""
    ap_types_or_skip()
    h = recorded_inputs(system_model, 2)
    cosim, emu = _pair(system_model, 12, 5)
    want, got = cosim.decode(h), emu.decode(h)
    assert np.array_equal(_bits(got), _bits(want)), f"max difference {np.abs(got - want).max()}"
    cosim.close(), emu.close()
