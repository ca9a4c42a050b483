"""quattro export-hls: files, round trip, and the C++ testbench on them."""
import shutil
import subprocess

import numpy as np
import pytest

from fpga_helpers import REPO, ap_types_or_skip, needs_compiler


@pytest.fixture()
def checkpoint(tmp_path, tiny_model):
    from quattro_ros.network.checkpoint import save_checkpoint

    return save_checkpoint(tiny_model, tmp_path / "ckpt", system="tiny")


def test_flatten_unflatten_round_trip(system_model):
    from quattro_ros.inference.fpga.layout import dims_from_model, flatten_weights, unflatten_weights

    dims = dims_from_model(system_model)
    flat = flatten_weights(system_model, dims)
    assert flat.dtype == np.float32 and flat.size == dims.weight_words
    for layer, tensors in zip(system_model.layers, unflatten_weights(flat, dims)):
        state = layer.state_dict()
        assert set(tensors) == {k for k in state if not k.endswith("_mask")}
        for name, value in tensors.items():
            np.testing.assert_array_equal(value, state[name].numpy())


def test_cli_writes_and_checks(checkpoint, tmp_path, capsys):
    from quattro_ros import cli
    from quattro_ros.inference.fpga.layout import dims_from_header, read_tensor, read_weights

    out = tmp_path / "hls"
    rc = cli.main(["export-hls", "--model", str(checkpoint), "--out", str(out), "--check", "--fixed", "16,6",
                   "--vectors", "3"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "round trip OK: 2 weight file(s)" in text
    for name in ("quattro_config.h", "weights.bin", "weights_fixed16_6.bin", "weights.json", "test_inputs.bin",
                 "test_expected.bin"):
        assert (out / name).is_file(), name
    dims = dims_from_header((out / "quattro_config.h").read_text())
    assert (dims.seq_len, dims.d_model, dims.n_head, dims.d_ff, dims.n_layers) == (11, 32, 4, 64, 2)
    flat, dims2, fixed = read_weights(out / "weights_fixed16_6.bin")
    assert dims2 == dims and fixed == (16, 6)
    assert (out / "weights_fixed16_6.bin").stat().st_size < (out / "weights.bin").stat().st_size
    assert read_tensor(out / "test_inputs.bin").shape == (3, 11, 32)


def test_round_trip_detects_a_changed_tensor(checkpoint, tmp_path, tiny_model):
    from quattro_ros.inference.fpga.layout import dims_from_model, flatten_weights, write_weights
    from quattro_ros.inference.fpga.export import check_round_trip

    dims = dims_from_model(tiny_model)
    flat = flatten_weights(tiny_model, dims)
    flat[5] += 1.0
    path = write_weights(tmp_path / "bad.bin", flat, dims)
    problems = check_round_trip(tiny_model, [path])
    assert len(problems) == 1 and "layers.0.self_attn.in_proj_weight" in problems[0]


def test_missing_checkpoint_is_a_clear_error(tmp_path, capsys):
    from quattro_ros import cli

    assert cli.main(["export-hls", "--model", str(tmp_path / "nope")]) == 2
    assert "does not exist" in capsys.readouterr().err


@needs_compiler
@pytest.mark.skipif(shutil.which("make") is None, reason="make not installed")
def test_makefile_testbench_passes_on_exported_vectors(checkpoint, tmp_path):
    from quattro_ros import cli

    out = tmp_path / "hls"
    assert cli.main(["export-hls", "--model", str(checkpoint), "--out", str(out), "--vectors", "4"]) == 0
    proc = subprocess.run(["make", "-s", "-C", str(REPO / "hls"), f"CONFIG_DIR={out}", f"BUILD_DIR={tmp_path / 'b'}",
                           f"VECTORS={out}", "run-tb"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "PASS" in proc.stdout and "max_abs_error" in proc.stdout


@needs_compiler
@pytest.mark.skipif(shutil.which("make") is None, reason="make not installed")
def test_fixed_point_testbench_tolerance_is_the_measured_error(checkpoint, tmp_path):
    """The exported tolerance of ap_fixed<12,5> (what vitis_hls.tcl reads) passes the C simulation's
    testbench, and half of it fails: it is the error of this width, not a number that always passes."""
    from quattro_ros import cli

    ap_types = ap_types_or_skip()
    out = tmp_path / "hls"
    assert cli.main(["export-hls", "--model", str(checkpoint), "--out", str(out), "--fixed", "12,5",
                     "--vectors", "3"]) == 0
    tol = float((out / "tolerance_fixed12_5.txt").read_text())
    assert 1e-4 < tol < 10

    def run_tb(t):
        return subprocess.run(["make", "-s", "-C", str(REPO / "hls"), f"CONFIG_DIR={out}", "NUMTYPE=fixed", "W=12",
                               "I=5", f"AP_TYPES={ap_types}", f"BUILD_DIR={tmp_path / 'b'}", f"VECTORS={out}",
                               f"TOL={t}", "run-tb"], capture_output=True, text=True, timeout=300)

    passed, failed = run_tb(tol), run_tb(tol / 2)
    assert passed.returncode == 0 and "PASS" in passed.stdout, passed.stdout + passed.stderr
    assert failed.returncode != 0 and "FAIL" in failed.stdout
