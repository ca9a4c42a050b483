"""``quattro sim``'s --fpga-* flags become the fpga backend's options."""
import argparse

import pytest

from quattro_ros.systems import InputError
from quattro_ros.tools import sim


def options(*argv):
    p = argparse.ArgumentParser()
    sim.configure(p)
    return sim.fpga_options(p.parse_args(list(argv)))


def test_no_fpga_flag_no_options():
    assert options("--backend", "torch") is None


def test_every_transport_option_has_a_flag(tmp_path):
    got = options("--backend", "fpga", "--fpga-transport", "pynq", "--fpga-fixed", "12,5", "--fpga-par", "32,16",
                  "--fpga-bitstream", "/b.bit", "--fpga-kernel-config", "/c.h")
    assert got == {"fpga_transport": "pynq", "number_type": "fixed", "fixed_width": 12, "fixed_int_bits": 5,
                   "par": 32, "par_out": 16, "bitstream": "/b.bit", "kernel_config": "/c.h"}
    assert options("--fpga-transport", "xrt", "--fpga-xclbin", "/k.xclbin")["xclbin"] == "/k.xclbin"


@pytest.mark.parametrize("flag,value,phrase", [("--fpga-fixed", "5,5", "0 < I < W"),
                                               ("--fpga-par", "0,4", "two positive integers"),
                                               ("--fpga-par", "32", "needs 2 values")])
def test_bad_values_are_input_errors(flag, value, phrase):
    with pytest.raises(InputError, match=phrase):
        options(flag, value)
