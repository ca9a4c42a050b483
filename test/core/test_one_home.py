"""Facts that files outside Python repeat for their reader (a params file, the kernel's Makefile, the docs),
each held to its one home in the code."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from quattro_ros.inference.fpga.params import DEFAULT_FIXED, FPGA_PARAMETERS
from quattro_ros.middleware.ros_args import load_params_file
from quattro_ros.systems import SYSTEMS, get_system
from quattro_ros.systems.base import BLEND_THRESHOLDS

ROOT = Path(__file__).resolve().parents[2]


def node_parameters(system: str, node: str) -> dict:
    """The values config/<system>.yaml gives ``node``."""
    values = {}
    for pattern, params in load_params_file(str(ROOT / "config" / f"{system}.yaml")):
        if pattern.endswith("/" + node):
            values.update(params)
    assert values, f"config/{system}.yaml has no {node} section"
    return values


@pytest.mark.parametrize("system", SYSTEMS)
def test_the_params_files_fpga_rows_are_the_backends_defaults(system):
    """config/<system>.yaml lists the fpga parameters with their defaults (fpga.params.FPGA_PARAMETERS),
    ap_fixed<fpga_fixed_width, fpga_fixed_int_bits> among them."""
    given = node_parameters(system, "mpc_node")
    defaults = {name: default for name, default, *_ in FPGA_PARAMETERS}
    assert set(defaults) <= set(given), sorted(set(defaults) - set(given))
    assert {name: given[name] for name in defaults} == defaults
    assert (given["fpga_fixed_width"], given["fpga_fixed_int_bits"]) == DEFAULT_FIXED


@pytest.mark.parametrize("system", SYSTEMS)
def test_the_params_files_blend_thresholds_are_the_systems(system):
    given = node_parameters(system, "blender_node")
    assert (given["eps_low"], given["eps_high"]) == get_system(system).blend_thresholds == BLEND_THRESHOLDS


def test_the_docs_give_the_blend_thresholds_of_the_code():
    lo, hi = BLEND_THRESHOLDS
    assert f"`eps_low = {lo!r}`, `eps_high = {hi!r}` for both systems" in (ROOT / "docs" / "reference.md").read_text()
    row = next(line for line in (ROOT / "docs" / "adding_a_robot.md").read_text().splitlines()
               if line.startswith("| `blend` |"))
    assert row.rstrip().endswith(f"| {lo!r}, {hi!r} |"), row


def test_the_kernels_builds_default_to_the_backends_number_type():
    """``make NUMTYPE=fixed`` builds ap_fixed<DEFAULT_FIXED>; the kernel's header has no width of its own
    (scripts/vitis_hls.tcl: test/fpga/test_cycle_model.py)."""
    makefile = (ROOT / "hls" / "Makefile").read_text()
    defaults = {name: int(value) for name, value in re.findall(r"^(W|I)\s*\?=\s*(\d+)\s*$", makefile, re.M)}
    assert (defaults["W"], defaults["I"]) == DEFAULT_FIXED
    header = (ROOT / "hls" / "include" / "qk_types.h").read_text()
    assert not re.search(r"#define QK_(W|I)\b", header)
    assert "#error" in header
