"""The width search of ``quattro bench fpga``: parsing, the pass rule, the smallest passing width."""
import json

import pytest

from quattro_ros.bench import fpga as bench_fpga
from quattro_ros.bench.fpga import parse_widths, smallest_keeping_quality, smallest_passing, width_passes


def _r(success, starts, cost=100.0, fallbacks=10):
    return {"success": success, "starts": starts, "cost_total": cost, "fallbacks": fallbacks}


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


def test_keeping_quality_bounds_cost_and_fallbacks_against_the_widest_width():
    ref = {(16, 6): {"c": _r(3, 3, 100.0, 10), "q": _r(2, 2, 50.0, 20)}}
    # A narrow width that passes only with the safety net's help: more fallbacks, or a higher cost.
    many_fallbacks = {(8, 4): {"c": _r(3, 3, 99.0, 12), "q": _r(2, 2, 50.0, 20)}, **ref}
    costly = {(8, 4): {"c": _r(3, 3, 100.0, 10), "q": _r(2, 2, 50.6, 20)}, **ref}
    fine = {(8, 4): {"c": _r(3, 3, 100.9, 11), "q": _r(2, 2, 49.0, 15)}, **ref}
    assert smallest_passing(many_fallbacks) == (8, 4)
    assert smallest_keeping_quality(many_fallbacks) == (16, 6)
    assert smallest_keeping_quality(costly) == (16, 6)
    assert smallest_keeping_quality(fine) == (8, 4)
    failed = {(8, 4): {"c": _r(2, 3, 90.0, 1), "q": _r(2, 2)}, **ref}
    assert smallest_keeping_quality(failed) == (16, 6)
    assert smallest_keeping_quality({(8, 4): {"c": {"error": "no backend"}}}) is None


def test_width_search_runs_each_width_and_system_and_reports(monkeypatch, tmp_path):
    calls = []

    def fake_width_set(name, path, width, starts, transport, confirm):
        calls.append((width, name, len(starts), transport, confirm))
        ok = len(starts) if (name == "cartpole" or width[0] >= 12) else len(starts) - 1
        return _r(ok, len(starts))

    monkeypatch.setattr(bench_fpga, "width_set", fake_width_set)
    progress = tmp_path / "p" / "progress.json"
    seen = []
    real_write = type(progress).write_text

    def spy(self, text, *a, **k):
        seen.append(json.loads(text))
        return real_write(self, text, *a, **k)

    monkeypatch.setattr(type(progress), "write_text", spy)
    out = bench_fpga.width_search(["cartpole", "quadrotor"], ((8, 4), (12, 5)), 3, 1, "emulate", 1, progress,
                                  run_key="v+git.abc 2026-01-01 00:00:00")
    assert [(c[0], c[1]) for c in calls] == [((8, 4), "cartpole"), ((8, 4), "quadrotor"),
                                             ((12, 5), "cartpole"), ((12, 5), "quadrotor")]
    assert all(c[2] == 3 and c[3] == "emulate" and c[4] == 1 for c in calls)
    assert out["smallest_passing"] == "ap_fixed<12,5>"
    row = out["per_width"]["ap_fixed<8,4>"]["quadrotor"]
    assert {k: row[k] for k in _r(2, 3)} == _r(2, 3)
    # Every set names its run and has its own UTC start / end and load average at both.
    for per_system in out["per_width"].values():
        for v in per_system.values():
            assert v["run"] == "v+git.abc 2026-01-01 00:00:00"
            assert v["utc_start"] <= v["utc_end"] and len(v["utc_start"]) == 19
            assert "load_start" in v and "load_end" in v
    assert out["smallest_keeping_quality"] == "ap_fixed<12,5>"
    assert len(seen) == 4 and not progress.exists()  # written after every set, removed when complete


def test_closed_loop_starts_are_the_acceptance_sets():
    from quattro_ros.bench.tf import closed_loop_starts

    assert closed_loop_starts("cartpole", 1).shape == (441, 4)
    quad = closed_loop_starts("quadrotor", 1)
    assert quad.shape == (100, 12)
    sub = closed_loop_starts("quadrotor", 1, 5)
    assert sub.shape == (5, 12) and all(any((row == q).all() for q in quad) for row in sub)


def _row(success, starts, run, t0="2026-01-01 10:00:00", t1="2026-01-01 10:09:00", loads=(1.5, 2.25)):
    return {**_r(success, starts), "run": run, "utc_start": t0, "utc_end": t1, "load_start": loads[0],
            "load_end": loads[1]}


def _search(per_width, **kw):
    return bench_fpga.summarize({"transport": "emulate", "seed": 1, "starts_per_system": "full sets",
                                 "per_width": per_width, **kw})


def test_a_run_for_one_system_keeps_the_other_systems_saved_results(tmp_path):
    saved = {"results": [{"system": "cartpole", "model_name": "cartpole"}, {"system": "quadrotor", "model_name": "old"}],
             "width_search": {"transport": "emulate", "seed": 1, "starts_per_system": "full sets",
                              "per_width": {"ap_fixed<8,4>": {"cartpole": _r(3, 3), "quadrotor": _r(1, 2)}}}}
    path = tmp_path / "fpga.json"
    path.write_text(json.dumps(saved))
    new_search = _search({"ap_fixed<8,4>": {"quadrotor": _r(2, 2)}})
    out, search, _ = bench_fpga.merge_saved([{"system": "quadrotor", "model_name": "new"}], new_search, {}, path,
                                            ["quadrotor"])
    assert [r["model_name"] for r in out] == ["cartpole", "new"]
    assert search["per_width"]["ap_fixed<8,4>"] == {"cartpole": _r(3, 3), "quadrotor": _r(2, 2)}
    assert search["smallest_passing"] == "ap_fixed<8,4>"
    # Another start set: nothing of the old search is mixed in.
    other = {**new_search, "starts_per_system": 5}
    assert bench_fpga.merge_saved([], other, {}, path, ["quadrotor"])[1]["per_width"] == other["per_width"]


def test_a_run_of_some_widths_replaces_only_those_sets_and_keeps_the_runs_rows_name(tmp_path):
    """Piecewise re-runs: one (width, system) set at a time; a saved run no row names any more is dropped."""
    old_runs = {"earlier": "numbers of an older run", "B": {"code": "v+git.bbb"}}
    saved = {"results": [], "width_search": {
        "transport": "emulate", "seed": 1, "starts_per_system": "full sets", "runs": old_runs,
        "per_width": {"ap_fixed<8,4>": {"cartpole": _row(3, 3, "earlier"), "quadrotor": _row(2, 2, "B")},
                      "ap_fixed<12,5>": {"cartpole": _row(3, 3, "earlier"), "quadrotor": _row(2, 2, "earlier")}}}}
    path = tmp_path / "fpga.json"
    path.write_text(json.dumps(saved))
    new_run = {"N": {"code": "v+git.nnn", "command": "quattro bench fpga", "utc_start": "x", "utc_end": "y",
                     "cpu": "cpu", "cores": 2, "python": "3"}}
    new = _search({"ap_fixed<8,4>": {"quadrotor": _row(2, 2, "N")}, "ap_fixed<4,2>": {"quadrotor": _row(1, 2, "N")}})
    _, search, runs = bench_fpga.merge_saved([], new, new_run, path, ["quadrotor"])
    assert list(search["per_width"]) == ["ap_fixed<4,2>", "ap_fixed<8,4>", "ap_fixed<12,5>"]  # ascending
    assert search["per_width"]["ap_fixed<8,4>"]["quadrotor"]["run"] == "N"
    assert search["per_width"]["ap_fixed<8,4>"]["cartpole"]["run"] == "earlier"
    assert search["per_width"]["ap_fixed<12,5>"]["quadrotor"]["run"] == "earlier"  # not re-run: kept
    assert "ap_fixed<4,2>" in search["per_width"] and "runs" not in search
    assert set(runs) == {"earlier", "N"}  # B is named by no row any more
    # Once every set is re-run, no older run is left.
    path.write_text(json.dumps({"results": [], "width_search": search, "runs": runs}))
    every = _search({w: {s: _row(2, 2, "M") for s in ("cartpole", "quadrotor")}
                     for w in ("ap_fixed<4,2>", "ap_fixed<8,4>", "ap_fixed<12,5>")})
    _, search, runs = bench_fpga.merge_saved([], every, {"M": new_run["N"]}, path, ["cartpole", "quadrotor"])
    assert set(runs) == {"M"}


def test_runs_split_by_system_and_started_in_the_same_second_keep_both_records(tmp_path):
    """Two processes, one per system, started in the same second: the second to finish merges the
    first's file, and each system's rows still name their own run (its own command)."""
    start = {"code": "v+git.abc", "utc_start": "2026-01-01 00:00:00", "utc_end": "x", "cpu": "cpu", "cores": 2,
             "python": "3"}
    cart = {**start, "command": "quattro bench fpga --systems cartpole"}
    quad = {**start, "command": "quattro bench fpga --systems quadrotor"}
    kc, kq = bench_fpga.run_key(cart, ["cartpole"]), bench_fpga.run_key(quad, ["quadrotor"])
    assert kc != kq
    path = tmp_path / "fpga.json"
    first = _search({"ap_fixed<8,4>": {"cartpole": _row(3, 3, kc)}})
    path.write_text(json.dumps({"results": [{"system": "cartpole", "model_name": "cartpole", "run": kc}],
                                "width_search": first, "runs": {kc: cart}}))
    second = _search({"ap_fixed<8,4>": {"quadrotor": _row(2, 2, kq)}})
    out, search, runs = bench_fpga.merge_saved([{"system": "quadrotor", "model_name": "quadrotor", "run": kq}],
                                               second, {kq: quad}, path, ["quadrotor"])
    assert runs[kc]["command"].endswith("cartpole") and runs[kq]["command"].endswith("quadrotor")
    assert {r["system"]: r["run"] for r in out} == {"cartpole": kc, "quadrotor": kq}
    assert search["per_width"]["ap_fixed<8,4>"]["cartpole"]["run"] == kc


def test_each_row_shows_its_code_version_utc_time_and_load():
    runs = {"v+git.abc 2026-01-01 10:00:00": {"code": "v+git.abc", "command": "quattro bench fpga --systems quadrotor",
                                              "utc_start": "2026-01-01 10:00:00", "utc_end": "2026-01-02 00:10:00",
                                              "cpu": "Xeon", "cores": 2, "python": "3.11", "numpy": "2",
                                              "load_start": 1.0, "load_end": 3.5,
                                              "thread_env": {"OMP_NUM_THREADS": "1"}},
            "earlier": "the numbers of an older run"}
    key = "v+git.abc 2026-01-01 10:00:00"
    assert bench_fpga.run_cell(runs, _row(2, 2, key)) == "v+git.abc, 2026-01-01 10:00-10:09 UTC, load 1.5 / 2.25"
    past_midnight = _row(2, 2, key, t0="2026-01-01 23:55:00", t1="2026-01-02 00:10:00")
    assert bench_fpga.run_cell(runs, past_midnight) == "v+git.abc, 2026-01-01 23:55-2026-01-02 00:10 UTC, load 1.5 / 2.25"
    assert bench_fpga.run_cell(runs, _row(2, 2, "earlier")) == "earlier"
    assert bench_fpga.run_cell(runs, _r(2, 2)) == "-"
    line = bench_fpga.run_line(key, runs[key])
    assert "`OMP_NUM_THREADS=1 quattro bench fpga --systems quadrotor`" in line and "2026-01-01 10:00:00 to 2026-01-02 00:10:00 UTC" in line
    assert "Load average (1 min) 1.0 at the start of the run, 3.5 at its end" in line
    assert bench_fpga.run_line("earlier", runs["earlier"]) == "Run earlier: the numbers of an older run"
    stopped = {**runs[key], "note": "Stopped after its first set."}
    assert "00:10:00 UTC. Stopped after its first set. Machine: Xeon" in bench_fpga.run_line(key, stopped)


def test_per_model_rows_from_before_runs_were_named_get_the_files_last_command(tmp_path):
    machine = {"cpu": "Xeon", "cores": 2, "python": "3.11", "load_start": 3.4, "load_end": 3.9}
    saved = {"results": [{"system": "cartpole", "model_name": "cartpole"},
                         {"system": "quadrotor", "model_name": "quadrotor", "run": "R"}],
             "runs": {"R": "a run"}, "command": "quattro bench fpga --skip-closed-loop", "machine": machine}
    path = tmp_path / "fpga.json"
    path.write_text(json.dumps(saved))
    out, _, runs = bench_fpga.merge_saved([], None, {}, path, [])
    assert [r["run"] for r in out] == [bench_fpga.EARLIER_PER_MODEL, "R"]
    text = runs[bench_fpga.EARLIER_PER_MODEL]
    assert "`quattro bench fpga --skip-closed-loop`" in text and "Load average (1 min) 3.4 at the start" in text
    # Re-run, the system's rows name the new run and the old description goes.
    out, _, runs = bench_fpga.merge_saved([{"system": "cartpole", "model_name": "cartpole", "run": "N"}], None,
                                          {"N": "new"}, path, ["cartpole"])
    assert sorted(r["run"] for r in out) == ["N", "R"] and set(runs) == {"N", "R"}
