"""The cycle ESTIMATE model in hls/cycle_model.py."""
import dataclasses

import pytest

from conftest import REPO


@pytest.fixture(scope="module")
def cm():
    from quattro_ros.inference.fpga_bench import load_cycle_model

    mod = load_cycle_model()
    assert mod.__file__ == str(REPO / "hls" / "cycle_model.py")
    return mod


def test_linear_is_trip_count_times_reuse(cm):
    a = cm.Assumptions(par=16, depth_linear=0, call_overhead=0)
    assert cm.linear_cycles(61, 128, 384, a) == 61 * 384 * 8


def test_estimate_is_labelled_and_consistent(cm):
    est = cm.estimate((61, 128, 4, 256, 3))
    assert "ESTIMATE" in est["label"]
    assert est["total_cycles"] > 3 * sum(v for k, v in est["per_layer_cycles"].items() if k != "attention") / 3
    assert est["latency_ms"]["80MHz"] == pytest.approx(1e3 * est["total_cycles"] / 80e6)
    assert est["latency_ms"]["200MHz"] == pytest.approx(1e3 * est["total_cycles"] / 200e6)


def test_more_parallelism_is_faster(cm):
    base = cm.Assumptions()
    cycles = [cm.estimate((101, 128, 4, 512, 3), dataclasses.replace(base, par=p))["total_cycles"]
              for p in (8, 16, 32, 64, 128)]
    assert cycles == sorted(cycles, reverse=True)


def test_accepts_kernel_dims(cm):
    from quattro_ros.inference.fpga_reference import PAPER_DIMS

    assert cm.estimate(PAPER_DIMS["cartpole"])["shape"]["seq_len"] == 61
    rows = cm.paper_comparison(pars=(16,))
    assert {r["system"] for r in rows} == {"cartpole", "quadrotor"}
