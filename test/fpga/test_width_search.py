"""The width search of ``quattro bench fpga``: parsing, the pass rule, the smallest passing width."""
import json

import pytest

from quattro_ros.tools import bench_fpga
from quattro_ros.tools.bench_fpga import parse_widths, smallest_passing, width_passes


def _r(success, starts):
    return {"success": success, "starts": starts}


def test_parse_widths_sorts_and_refuses_nonsense():
    assert parse_widths("16,6 8,4 16,6 12,5") == ((8, 4), (12, 5), (16, 6))
    assert parse_widths(["24,10", "4,2"]) == ((4, 2), (24, 10))
    for bad in ("16", "6,6", "40,12", "0,1"):
        with pytest.raises(ValueError):
            parse_widths(bad)


def test_a_width_passes_only_when_every_system_passes_every_start():
    assert width_passes({"cartpole": _r(441, 441), "quadrotor": _r(100, 100)})
    assert not width_passes({"cartpole": _r(440, 441), "quadrotor": _r(100, 100)})
    assert not width_passes({"cartpole": _r(441, 441), "quadrotor": {"error": "backend unavailable"}})
    assert not width_passes({"cartpole": _r(0, 0)})
    assert not width_passes({})


def test_smallest_passing_width():
    results = {(16, 6): {"c": _r(3, 3)}, (8, 4): {"c": _r(2, 3)}, (12, 5): {"c": _r(3, 3)},
               (24, 10): {"c": _r(3, 3)}}
    assert smallest_passing(results) == (12, 5)
    # Not monotone: the narrowest passing width is still the answer.
    assert smallest_passing({(8, 4): {"c": _r(3, 3)}, (12, 5): {"c": _r(1, 3)}}) == (8, 4)
    assert smallest_passing({(8, 4): {"c": _r(1, 3)}}) is None
    assert smallest_passing({}) is None


def test_width_search_runs_each_width_and_system_and_reports(monkeypatch, tmp_path):
    calls = []

    def fake_width_set(name, path, width, starts, transport, confirm):
        calls.append((width, name, len(starts), transport, confirm))
        ok = len(starts) if (name == "cartpole" or width[0] >= 12) else len(starts) - 1
        return {"success": ok, "starts": len(starts)}

    monkeypatch.setattr(bench_fpga, "width_set", fake_width_set)
    progress = tmp_path / "p" / "progress.json"
    seen = []
    real_write = type(progress).write_text

    def spy(self, text, *a, **k):
        seen.append(json.loads(text))
        return real_write(self, text, *a, **k)

    monkeypatch.setattr(type(progress), "write_text", spy)
    out = bench_fpga.width_search(["cartpole", "quadrotor"], ((8, 4), (12, 5)), 3, 1, "emulate", 1, progress)
    assert [(c[0], c[1]) for c in calls] == [((8, 4), "cartpole"), ((8, 4), "quadrotor"),
                                             ((12, 5), "cartpole"), ((12, 5), "quadrotor")]
    assert all(c[2] == 3 and c[3] == "emulate" and c[4] == 1 for c in calls)
    assert out["smallest_passing"] == "ap_fixed<12,5>"
    assert out["per_width"]["ap_fixed<8,4>"]["quadrotor"] == {"success": 2, "starts": 3}
    assert len(seen) == 4 and not progress.exists()  # written after every set, removed when complete


def test_closed_loop_starts_are_the_acceptance_sets():
    from quattro_ros.tools.bench_tf import closed_loop_starts

    assert closed_loop_starts("cartpole", 1).shape == (441, 4)
    quad = closed_loop_starts("quadrotor", 1)
    assert quad.shape == (100, 12)
    sub = closed_loop_starts("quadrotor", 1, 5)
    assert sub.shape == (5, 12) and all(any((row == q).all() for q in quad) for row in sub)
