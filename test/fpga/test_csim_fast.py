"""The C-simulation fast path (hls/include/qk_csim_fast.h) computes the very bits of the plain ap_fixed loops."""
import numpy as np
import pytest

from fpga_helpers import ap_types_or_skip, needs_compiler, recorded_inputs

pytestmark = needs_compiler


def _decode(model, width, int_bits, h, extra_flags=()):
    from quattro_ros.inference.fpga.layout import dims_from_model, flatten_weights
    from quattro_ros.inference.fpga.build import build_cosim_library
    from quattro_ros.inference.fpga.transports import CosimTransport

    dims = dims_from_model(model)
    lib = build_cosim_library(dims, "fixed", width, int_bits, extra_flags=extra_flags)
    tr = CosimTransport(dims, "fixed", width, int_bits, library=lib)
    tr.load_weights(flatten_weights(model, dims))
    out = tr.decode(h)
    tr.close()
    return out, lib


# <12,5>: 32-bit accumulator in a 64-bit word; <32,12>: 72-bit accumulator in 128 bits.
@pytest.mark.parametrize("width,int_bits", [(12, 5), (32, 12)])
def test_fast_path_is_bit_identical_to_the_plain_loops(tiny_model, width, int_bits):
    ap_types_or_skip()
    h = recorded_inputs(tiny_model, 6)
    h[3:] *= 8.0  # some inputs saturate data_t
    fast, fast_lib = _decode(tiny_model, width, int_bits, h)
    plain, plain_lib = _decode(tiny_model, width, int_bits, h, extra_flags=("-DQK_CSIM_FAST=0",))
    assert fast_lib != plain_lib  # two different builds
    assert np.array_equal(fast.view(np.uint32), plain.view(np.uint32))


def test_fast_path_refuses_widths_it_cannot_hold(tiny_model):
    """QK_CSIM_FAST=1 with W > 32 is a compile error, not a wrong answer."""
    from quattro_ros.inference.fpga.layout import FpgaError, dims_from_model
    from quattro_ros.inference.fpga.build import build_cosim_library

    ap_types_or_skip()
    with pytest.raises(FpgaError, match="QK_CSIM_FAST needs"):
        build_cosim_library(dims_from_model(tiny_model), "fixed", 40, 12, extra_flags=("-DQK_CSIM_FAST=1",))
