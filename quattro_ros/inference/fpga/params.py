"""The fpga backend's settings as ROS parameters and CLI flags: one table for both.

``mpc_node`` declares a parameter per row of :data:`FPGA_PARAMETERS` (beside
``fpga_transport``) and ``quattro sim`` has a flag per row; both turn their
values into ``FpgaBackend`` keywords with :func:`backend_options`. Which
transport uses which option is the transport's business
(``transports``: each names its options); the others are ignored.
"""
from __future__ import annotations

# ap_fixed<W, I> of the fixed-point kernel unless told: the narrowest width that keeps iLQR-TF's
# quality (quattro bench fpga). The one home of the default: the cycle estimate reads it, and the
# builds outside Python (hls/Makefile, hls/scripts/vitis_hls.tcl) are held to it by tests.
DEFAULT_FIXED = (12, 5)
# The emulate transport's number type, in the words its refusal, the parameter description, `quattro sim
# --help` and the README all use (test/fpga/test_node_parameters.py holds them to it).
EMULATE_NEEDS_FIXED = (f"the emulate transport emulates the ap_fixed kernel only: set fpga_number_type:=fixed "
                       f"(ap_fixed<fpga_fixed_width, fpga_fixed_int_bits>, default {DEFAULT_FIXED[0]},"
                       f"{DEFAULT_FIXED[1]}); quattro sim: --fpga-fixed {DEFAULT_FIXED[0]},{DEFAULT_FIXED[1]}")

# (ROS parameter, default, description, choices, value_range, FpgaBackend keyword)
FPGA_PARAMETERS = (
    ("fpga_number_type", "float", "fpga kernel arithmetic: float, or fixed = ap_fixed<fpga_fixed_width, "
     f"fpga_fixed_int_bits>; {EMULATE_NEEDS_FIXED}", ("float", "fixed"), None, "number_type"),
    ("fpga_fixed_width", DEFAULT_FIXED[0], "W of ap_fixed<W, I> (fpga_number_type fixed)", None, (2, 64, 1),
     "fixed_width"),
    ("fpga_fixed_int_bits", DEFAULT_FIXED[1], "I of ap_fixed<W, I>, 0 < I < W", None, (1, 63, 1), "fixed_int_bits"),
    ("fpga_par", 16, "kernel parallelism (cosim build): input columns per cycle of every linear layer; "
     "must divide d_model and d_ff", None, (1, 1024, 1), "par"),
    ("fpga_par_out", 1, "kernel parallelism (cosim build): outputs per cycle of every linear layer; "
     "must divide d_model and d_ff", None, (1, 1024, 1), "par_out"),
    ("fpga_bitstream", "", "pynq transport: the .bit built from hls/ (its .hwh beside it)", None, None,
     "bitstream"),
    ("fpga_xclbin", "", "xrt transport: the .xclbin built from hls/", None, None, "xclbin"),
    ("fpga_kernel_config", "", "pynq/xrt: the quattro_config.h the image was built from ('' = the one beside "
     "the image; an image without one is refused)", None, None, "kernel_config"),
)
FPGA_PARAMETER_NAMES = tuple(row[0] for row in FPGA_PARAMETERS)


def backend_options(values: dict) -> dict:
    """``{parameter: value}`` (``fpga_transport`` and any of FPGA_PARAMETERS) -> FpgaBackend keywords.

    Missing parameters take their defaults; an empty path means "not given".
    """
    out = {"fpga_transport": values.get("fpga_transport", "cosim")}
    for name, default, _desc, _choices, _range, keyword in FPGA_PARAMETERS:
        value = values.get(name, default)
        if value != "":
            out[keyword] = value
    return out


def describe(values: dict) -> str:
    """``"cosim, ap_fixed<12,5>"``: what the diagnostics call this fpga configuration."""
    o = backend_options(values)
    number = (f"ap_fixed<{o['fixed_width']},{o['fixed_int_bits']}>" if o["number_type"] == "fixed" else "float")
    return f"{o['fpga_transport']}, {number}"
