"""Every fpga transport driven through mpc_node's parameters (DDS middleware, in process).

The board drivers (pynq, pyxrt) are not installed here: their transports must
refuse clearly, leave exact iLQR in charge and say why in the diagnostics.
"""
import importlib.util

import pytest

from fpga_helpers import REPO
from quattro_ros.inference.fpga.layout import KernelDims, config_header

MODEL = REPO / "models" / "cartpole_small"
pytestmark = pytest.mark.skipif(not (MODEL / "model_card.json").is_file(), reason="no shipped cartpole_small")


@pytest.fixture()
def start_node(mpc_node):
    """``start(**params)`` -> an MpcNode with those ROS parameters (iLQR-TF on the fpga backend)."""
    return lambda **params: mpc_node(**{"solver": "ilqr_tf", "inference_backend": "fpga", "model_path": str(MODEL),
                                        **params})


def diagnostics(node):
    values, level, message = node.diagnostic_values()
    return values, message


def assert_exact_ilqr_with(node, *phrases):
    values, message = diagnostics(node)
    assert node.mpc.settings.solver == "ilqr" and node.mpc.predictor is None
    assert values["backend_status"] == "exact iLQR (fallback)" and values["solver"] == "ilqr"
    for phrase in phrases:
        assert phrase in values["backend_error"] and phrase in message, values["backend_error"]


def pretend_installed(monkeypatch, package):
    from quattro_ros.inference.fpga import transports as fpga_transports

    real = importlib.util.find_spec
    monkeypatch.setattr(fpga_transports.importlib.util, "find_spec",
                        lambda name, *a: object() if name == package else real(name, *a))


def test_emulate_runs_in_the_fixed_point_the_parameters_ask_for(start_node):
    node = start_node(fpga_transport="emulate", fpga_number_type="fixed", fpga_fixed_width=10,
                      fpga_fixed_int_bits=4)
    assert node.mpc.settings.solver == "ilqr_tf"
    info = node.mpc.predictor.info()
    assert info["transport"]["transport"] == "emulate" and info["transport"]["width"] == 10
    assert info["transport"]["int_bits"] == 4
    assert "fpga (emulate, ap_fixed<10,4>)" in diagnostics(node)[0]["backend_status"]


def test_emulate_from_its_defaults_names_the_one_parameter_to_set(start_node):
    """Defaults (float) are refused with the parameter and value to set, and setting just that one runs."""
    assert_exact_ilqr_with(start_node(fpga_transport="emulate"), "set fpga_number_type:=fixed",
                           "quattro sim: --fpga-fixed 12,5", "float kernel runs on fpga_transport 'cosim'")
    node = start_node(fpga_transport="emulate", fpga_number_type="fixed")
    assert node.mpc.settings.solver == "ilqr_tf"
    assert "fpga (emulate, ap_fixed<12,5>)" in diagnostics(node)[0]["backend_status"]


def test_readme_help_and_parameter_say_the_same_of_emulate():
    import argparse

    from quattro_ros.inference.fpga.params import EMULATE_NEEDS_FIXED
    from quattro_ros.nodes.mpc_node import PARAMETERS
    from quattro_ros.tools import sim

    def words(text):
        return " ".join(text.split())

    parser = argparse.ArgumentParser()
    sim.configure(parser)
    declared = {p.name: p for p in PARAMETERS}
    assert EMULATE_NEEDS_FIXED in declared["fpga_number_type"].description
    assert EMULATE_NEEDS_FIXED in words(parser.format_help())
    assert EMULATE_NEEDS_FIXED in words((REPO / "README.md").read_text())


def test_cosim_builds_the_parallelism_the_parameters_ask_for(start_node):
    node = start_node(fpga_transport="cosim", fpga_par=16, fpga_par_out=4)
    compiled = node.mpc.predictor.info()["transport"]
    assert compiled["par"] == 16 and compiled["par_out"] == 4 and compiled["number_type"] == "float"


def test_cosim_parallelism_that_does_not_divide_the_model_is_refused(start_node):
    assert_exact_ilqr_with(start_node(fpga_transport="cosim", fpga_par=16, fpga_par_out=3),
                           "compiling the HLS C-simulation failed", "QK_PAR_OUT must divide")


def test_pynq_without_its_package(start_node, tmp_path):
    bit = tmp_path / "quattro.bit"
    bit.write_bytes(b"")
    assert_exact_ilqr_with(start_node(fpga_transport="pynq", fpga_bitstream=str(bit)),
                           "PYNQ package, which is not installed")


def test_xrt_without_its_package(start_node, tmp_path):
    xclbin = tmp_path / "quattro.xclbin"
    xclbin.write_bytes(b"")
    assert_exact_ilqr_with(start_node(fpga_transport="xrt", fpga_xclbin=str(xclbin)),
                           "pyxrt, which is not installed")


def test_board_image_without_path(start_node, monkeypatch):
    pretend_installed(monkeypatch, "pyxrt")
    assert_exact_ilqr_with(start_node(fpga_transport="xrt"), "needs the 'xclbin' option")


@pytest.mark.parametrize("transport,package,param", [("pynq", "pynq", "fpga_bitstream"),
                                                     ("xrt", "pyxrt", "fpga_xclbin")])
def test_board_image_needs_the_config_it_was_built_for(start_node, monkeypatch, tmp_path, transport, package,
                                                       param):
    pretend_installed(monkeypatch, package)
    image = tmp_path / "kernel.img"
    image.write_bytes(b"")
    assert_exact_ilqr_with(start_node(fpga_transport=transport, **{param: str(image)}),
                           "no kernel config", "seq_len 61, d_model 64")
    other = tmp_path / "other_config.h"
    other.write_text(config_header(KernelDims(seq_len=61, d_model=128, n_head=4, d_ff=256, n_layers=3)))
    assert_exact_ilqr_with(start_node(fpga_transport=transport, fpga_kernel_config=str(other), **{param: str(image)}),
                           "other dimensions", "checkpoint seq_len 61, d_model 64",
                           "kernel seq_len 61, d_model 128")


def test_parameters_are_declared_with_ranges_and_choices():
    from quattro_ros.inference.fpga.params import FPGA_PARAMETERS, backend_options
    from quattro_ros.nodes.mpc_node import PARAMETERS, RELOAD_ON

    declared = {p.name: p for p in PARAMETERS}
    for name, default, _desc, choices, value_range, _kw in FPGA_PARAMETERS:
        assert declared[name].default == default and name in RELOAD_ON
        assert (declared[name].choices, declared[name].value_range) == (choices, value_range)
    assert declared["fpga_number_type"].choices == ("float", "fixed")
    # Empty paths are "not given"; every other value becomes the backend keyword.
    assert backend_options({"fpga_transport": "xrt", "fpga_xclbin": "/k.xclbin"}) == {
        "fpga_transport": "xrt", "number_type": "float", "fixed_width": 12, "fixed_int_bits": 5, "par": 16,
        "par_out": 1, "xclbin": "/k.xclbin"}


def test_the_backend_and_the_node_default_to_the_same_fixed_point_width():
    """``FpgaBackend(number_type="fixed")`` from Python and ``fpga_number_type:=fixed`` on the node run the
    same ap_fixed<W, I> unless told otherwise."""
    import inspect

    from quattro_ros.inference.fpga.backend import FpgaBackend
    from quattro_ros.nodes.mpc_node import PARAMETERS

    declared = {p.name: p.default for p in PARAMETERS}
    signature = inspect.signature(FpgaBackend.__init__).parameters
    assert (signature["fixed_width"].default, signature["fixed_int_bits"].default) == (
        declared["fpga_fixed_width"], declared["fpga_fixed_int_bits"]) == (12, 5)
