"""The cycle and resource ESTIMATE (quattro_ros.inference.fpga.cycles) follows the kernel's sources."""
import json
import shutil
import subprocess
import sys

import pytest

from fpga_helpers import REPO
from quattro_ros.inference.fpga import cycles as fc
from quattro_ros.inference.fpga.params import DEFAULT_FIXED

CARTPOLE = fc.Shape.of(fc.PAPER_SHAPES["cartpole"])
QUADROTOR = fc.Shape.of(fc.PAPER_SHAPES["quadrotor"])
LOAD_LOOPS = {"qk_decoder.cpp:copy_vector", "qk_decoder.cpp:copy_cols"}  # MODE_LOAD_WEIGHTS: not estimated


@pytest.fixture()
def hls_copy(tmp_path):
    """A copy of hls/ to edit: the model must follow what the copy says."""
    dst = tmp_path / "hls"
    shutil.copytree(REPO / "hls", dst, ignore=shutil.ignore_patterns("build"))
    return dst


def edit(root, rel, old, new):
    path = root / rel
    text = path.read_text()
    assert old in text, f"{old!r} not in {rel}"
    path.write_text(text.replace(old, new))


def test_every_pipeline_of_the_kernel_is_in_the_model_and_back():
    kernel = fc.read_kernel()
    pipelined = {k for k, loop in kernel.loops.items() if loop.ii is not None}
    modelled = {k for keys in fc.PIPELINES.values() for k in keys}
    assert pipelined - LOAD_LOOPS == modelled
    assert kernel.calls == fc.LAYER_CALLS  # the stage list is the layer's call list


def test_linear_cycles_are_trip_counts_times_the_ii_read_from_the_pragma(hls_copy):
    cfg = fc.Config(CARTPOLE, par=32, par_out=16)
    a = fc.Assumptions()
    base = fc.estimate(CARTPOLE, a, cfg, fc.read_kernel(hls_copy))["per_layer_cycles"]["in_proj"]
    depth = a.fixed_mul + fc.adder_tree(128) + 2
    assert base == a.call_overhead + 61 * (384 // 16) * (128 // 32) + depth
    edit(hls_copy, "include/qk_linear.h", "#pragma HLS PIPELINE II = CFG::reuse",
         "#pragma HLS PIPELINE II = 2 * CFG::reuse")
    doubled = fc.estimate(CARTPOLE, a, cfg, fc.read_kernel(hls_copy))["per_layer_cycles"]["in_proj"]
    assert doubled - base == 61 * 24 * 4


def test_trip_counts_are_read_from_the_loops(hls_copy):
    cfg = fc.Config(QUADROTOR, par=32, par_out=16)
    before = fc.estimate(QUADROTOR, cfg=cfg, kernel=fc.read_kernel(hls_copy))["per_layer_cycles"]["attention"]
    edit(hls_copy, "include/qk_attention.h", "for (unsigned n = 0; n < CFG::triangle; ++n)",
         "for (unsigned n = 0; n < CFG::seq_len * CFG::seq_len; ++n)")
    after = fc.estimate(QUADROTOR, cfg=cfg, kernel=fc.read_kernel(hls_copy))["per_layer_cycles"]["attention"]
    assert after - before == 101 * 101 - 101 * 102 // 2


def test_unreadable_bound_is_an_error_not_a_guess(hls_copy):
    edit(hls_copy, "include/qk_attention.h", "for (unsigned n = 0; n < CFG::triangle; ++n)",
         "for (unsigned n = 0; n <= CFG::triangle; ++n)")
    with pytest.raises(ValueError, match="not a trip count"):
        fc.read_kernel(hls_copy)


@pytest.mark.parametrize("par,par_out", fc.REPORT_PARALLELISM)
def test_every_array_read_in_a_pipeline_is_partitioned_for_its_ii(par, par_out):
    kernel = fc.read_kernel()
    for shape in (CARTPOLE, QUADROTOR):
        assert fc.partition_problems(kernel, fc.Config(shape, par=par, par_out=par_out)) == []


def test_missing_layernorm_partition_is_found(hls_copy):
    edit(hls_copy, "src/qk_decoder.cpp",
         "#pragma HLS ARRAY_PARTITION variable = g_norm1_w cyclic factor = QK_LN_PAR dim = 2\n", "")
    problems = fc.partition_problems(fc.read_kernel(hls_copy), fc.Config(CARTPOLE, par=32, par_out=16))
    assert problems and all("g_norm1_w (gamma)" in p for p in problems)


def test_float_sums_are_chains_wherever_they_are():
    a = fc.Assumptions()
    fixed = fc.estimate(CARTPOLE, a, fc.Config(CARTPOLE, par=32, par_out=16))
    flt = fc.estimate(CARTPOLE, a, fc.Config(CARTPOLE, 32, 0, par=32, par_out=16))
    # The float linear's dot product is a chain of n_in adds; the fixed one an adder tree.
    extra = fc.float_chain(128, a) + a.fmul - a.fixed_mul - fc.adder_tree(128)
    assert flt["per_layer_cycles"]["in_proj"] - fixed["per_layer_cycles"]["in_proj"] == extra
    # Layer norm holds two d_model-long float chains (sum, squared deviations) in both builds.
    assert fc.depths(fc.Config(CARTPOLE), a)["qk_layernorm.h:tokens"] > 2 * fc.float_chain(128, a)


def test_a_small_part_does_not_fit_and_streamed_weights_are_charged():
    cfg = fc.Config(CARTPOLE, par=32, par_out=16)
    small = fc.Part("tiny", dsp=100, bram36=50, uram=0, lut=10_000, ff=20_000)
    on_chip = fc.estimate(CARTPOLE, cfg=cfg)
    streamed = fc.estimate(CARTPOLE, cfg=cfg, part=small)
    assert on_chip["resources"]["fits"] and on_chip["resources"]["weights_on_chip"]
    assert not streamed["resources"]["fits"] and not streamed["resources"]["weights_on_chip"]
    words = 384 * 128 + 128 * 128 + 2 * 256 * 128  # one layer's matrices, re-read for each of 61 tokens
    assert streamed["total_cycles"] >= 3 * 61 * words * 16 // 512 > on_chip["total_cycles"]


def test_the_latency_build_meets_the_paper_targets_and_fits():
    rows = {(r["system"], r["parallelism"]): r for r in fc.configurations()}
    build = "{}x{}".format(*fc.LATENCY_BUILD)
    for system in fc.PAPER_SHAPES:
        r = rows[(system, build)]
        assert r["cycles"] <= r["target_cycles"] and r["fits"], r
    assert rows[("cartpole", "16x1")]["cycles"] > 10 * rows[("cartpole", build)]["cycles"]


def test_json_command_prints_one_object_per_configuration():
    out = subprocess.run([sys.executable, str(REPO / "hls" / "cycle_model.py"), "--json"], capture_output=True,
                         text=True, check=True).stdout.splitlines()
    rows = [json.loads(line) for line in out]
    assert len(rows) == len(fc.PAPER_SHAPES) * len(fc.REPORT_PARALLELISM)
    for r in rows:
        assert {"system", "cycles", "dsp", "bram", "fits", "width", "parallelism", "part"} <= set(r)
        assert r["label"] == "ESTIMATE" and "Kintex UltraScale+" in r["part"]


def test_readme_figures_are_the_command_output():
    """hls/README.md's estimate section is what `python hls/cycle_model.py --write-readme` writes now."""
    readme = (REPO / "hls" / "README.md").read_text()
    assert fc.with_report(readme, fc.report(fc.configurations())) == readme


def test_derived_constants_are_read_from_the_config_struct(hls_copy):
    """decoder_config's row_par (two rows of the weighted sum per cycle) comes from qk_decoder.h."""
    cfg = fc.Config(QUADROTOR, par=32, par_out=16)
    two = fc.estimate(QUADROTOR, cfg=cfg, kernel=fc.read_kernel(hls_copy))
    edit(hls_copy, "include/qk_decoder.h", "row_par = QK_SEQ_LEN >= 32 ? 2 : 1;", "row_par = 1;")
    one = fc.estimate(QUADROTOR, cfg=cfg, kernel=fc.read_kernel(hls_copy))
    assert one["per_layer_cycles"]["attention"] - two["per_layer_cycles"]["attention"] == 101 * (101 - 51)
    assert one["resources"]["dsp"] < two["resources"]["dsp"]


def test_the_vitis_script_builds_the_configuration_the_estimate_describes():
    """hls/scripts/vitis_hls.tcl's defaults (parallelism, layer-norm lanes, width, part) are the
    latency-oriented build of the estimate: the script and the README's figures describe one kernel."""
    import re

    tcl = (REPO / "hls" / "scripts" / "vitis_hls.tcl").read_text()
    defaults = {name: int(v) for name, v in re.findall(r"\[env_or (QK_\w+) (\d+)\]", tcl)}
    cfg = fc.Config(CARTPOLE)
    assert defaults == {"QK_PAR": fc.LATENCY_BUILD[0], "QK_PAR_OUT": fc.LATENCY_BUILD[1], "QK_LN_PAR": cfg.ln_par}
    assert re.search(r"set fixed_w \[arg 3 (\d+)\]", tcl).group(1) == str(DEFAULT_FIXED[0])
    assert re.search(r"set fixed_i \[arg 4 (\d+)\]", tcl).group(1) == str(DEFAULT_FIXED[1])
    part = re.search(r'set part\s+\[arg \$rest "([^"]+)"\]', tcl).group(1)
    assert fc.PART.name.startswith(part + " ")
