"""ap_fixed builds: they run, stay finite, and the error shrinks with the width."""
import numpy as np
import torch

from fpga_helpers import ap_types_or_skip, needs_compiler, recorded_inputs

pytestmark = needs_compiler


def test_fixed_point_builds_are_finite_and_bounded(tiny_model):
    from quattro_ros.inference.fpga.backend import FpgaBackend

    ap_types_or_skip()
    h = recorded_inputs(tiny_model, 8)
    with torch.no_grad():
        want = tiny_model.decode(torch.from_numpy(h)).numpy()
    mse = {}
    for w, i in ((16, 6), (24, 10)):
        backend = FpgaBackend(model=tiny_model, number_type="fixed", fixed_width=w, fixed_int_bits=i)
        assert backend.transport.compiled == {"number_type": "fixed", "width": w, "int_bits": i, "par": 16,
                                            "par_out": 1}
        got = backend.decode(h)
        assert np.isfinite(got).all()
        err = got - want
        mse[w] = float((err ** 2).mean())
        # Layer-norm outputs are O(1); 10 fractional bits leave ~1e-3 per op.
        assert np.abs(err).max() < 0.2, f"ap_fixed<{w},{i}> max abs error {np.abs(err).max():.3g}"
        out = backend.predict(np.zeros((6, 2)), np.zeros((2, 3)))
        assert np.isfinite(out).all()
        backend.close()
    assert mse[24] < mse[16] / 10, mse


def test_python_quantizer_matches_the_kernel_type():
    """fpga.layout.quantize (used for the board's weight files) rounds like data_t: half to even, saturating."""
    from quattro_ros.inference.fpga.layout import from_fixed, quantize, to_fixed

    lsb = 2.0 ** -10
    vals = np.array([0.5 * lsb, 1.5 * lsb, -0.5 * lsb, 1000.0, -1000.0, 0.3], dtype=np.float32)
    q = quantize(vals, 16, 6)
    assert q[0] == 0.0 and q[1] == 2 * lsb and q[2] == 0.0
    assert q[3] == 32 - lsb and q[4] == -32
    assert abs(q[5] - 0.3) <= lsb / 2
    words = to_fixed(vals, 16, 6)
    assert words.dtype.itemsize == 2
    np.testing.assert_array_equal(from_fixed(words, 16, 6).astype(np.float32), q)
