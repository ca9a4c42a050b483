"""``quattro bench chain``: the crossover it reports, its place among the suites, and the models it ships
(each trained for the chain that ``robots/chain_<n>.yaml`` states now)."""
from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from quattro_ros.assembly.factory import default_model_path, resolve_system
from quattro_ros.bench import chain, suites

ROBOTS = Path(__file__).resolve().parents[2] / "robots"


def result(nv, tf_ms, exact_ms):
    return {"nq_nv_nu": [nv, nv, nv], "configs": [{"config": "exact iLQR", "per_iteration_ms": exact_ms},
                                                   {"config": "iLQR-TF", "per_iteration_ms": tf_ms}]}


@pytest.mark.parametrize("tf_ms,expected", [((3, 2.6, 1, 1), 8), ((3, 3, 3, 3), None), ((1, 1, 1, 1), 2),
                                            ((1, 3, 1, 1), 8), ((3, 1, 1, 5), None)])
def test_the_crossover_is_where_tf_stays_faster_up_to_the_largest_chain(tf_ms, expected):
    results = [result(nv, tf, 2.5) for nv, tf in zip((2, 4, 8, 12), tf_ms)]
    assert chain.crossover(results, "iLQR-TF", "exact iLQR") == expected


def test_the_chain_suite_is_one_of_the_benchmarks():
    p = argparse.ArgumentParser()
    suites.configure(p)
    args = p.parse_args(["chain", "--links", "2", "6", "--train-minutes", "1.5", "--retrain"])
    assert (args.links, args.train_minutes, args.retrain) == ([2, 6], 1.5, True)
    assert "chain" in suites.SUITES


@pytest.mark.parametrize("n", chain.LINKS)
def test_the_shipped_model_is_trained_for_the_shipped_chain(n):
    s = resolve_system(str(ROBOTS / f"chain_{n}.yaml"))
    assert chain.trained_for(default_model_path(s.name), s)
    assert (default_model_path(s.name) / "model.safetensors").stat().st_size < 2 * 2 ** 20
