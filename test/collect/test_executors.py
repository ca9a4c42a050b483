"""Executors (``tools.executors``): local and Ray give the same collection, in job order; bad options say why."""
import sys

import numpy as np
import pytest

from quattro_ros.cli import main
from quattro_ros.tools.collect import collect_jobs, make_starts, run_jobs
from quattro_ros.tools.executors import ExecutorError, check_address, make_executor

LOOPBACK = "127.0.0.1"


def tiny_jobs():
    """Three short cart-pole episodes; the first runs longest, so it finishes last on two workers."""
    jobs = collect_jobs("cartpole", make_starts("cartpole", 3, seed=2), duration=0.06, every=1, max_iterations=10)
    jobs[0] = (*jobs[0][:3], 0.2, *jobs[0][4:])
    return jobs


def test_ray_collects_what_the_local_pool_collects():
    ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install -e '.[ray]')")
    with make_executor("local", 2) as local:
        expected = run_jobs(tiny_jobs(), local)
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="warning")
    try:
        with make_executor("ray", 2) as executor:
            assert executor.describe()["cluster_cpus"] == 2
            got = run_jobs(tiny_jobs(), executor)
        assert ray.is_initialized()  # the test's Ray is the test's to stop
    finally:
        ray.shutdown()
    ids = got["arrays"]["start_id"]
    assert np.all(np.diff(ids) >= 0) and set(ids) == {0, 1, 2}   # job order, not finishing order
    assert (ids == 0).sum() > (ids == 1).sum()                     # the long episode is job 0
    for key, value in expected["arrays"].items():
        np.testing.assert_array_equal(got["arrays"][key], value, err_msg=key)
    np.testing.assert_array_equal(got["final_error"], expected["final_error"])


def test_unknown_executor_and_misplaced_address():
    with pytest.raises(ExecutorError, match="unknown executor 'dask'; choose from local, ray"):
        make_executor("dask", 1)
    with pytest.raises(ExecutorError, match="--address is for --executor ray"):
        make_executor("local", 1, address="auto")
    with pytest.raises(ExecutorError, match="--workers must be >= 1"):
        make_executor("local", 0)


@pytest.mark.parametrize("address", ["nonsense", "ray://", "head:99999", "http://head:6379", "head:", ":6379"])
def test_bad_addresses_are_refused_before_ray_is_asked(address):
    with pytest.raises(ExecutorError, match="expected auto, host:port"):
        check_address(address)


def test_the_ray_an_executor_starts_for_itself_stays_on_loopback():
    """Left to itself Ray's processes talk to each other over the host's network address; this one must
    not send a byte anywhere but 127.0.0.1."""
    ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install -e '.[ray]')")
    with make_executor("ray", 1):
        assert {node["NodeManagerAddress"] for node in ray.nodes()} == {LOOPBACK}
    assert not ray.is_initialized()


def test_the_tests_ray_stays_on_loopback_too():
    ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install -e '.[ray]')")
    ray.init(address="local", num_cpus=1, include_dashboard=False, logging_level="warning")
    try:
        assert {node["NodeManagerAddress"] for node in ray.nodes()} == {LOOPBACK}
    finally:
        ray.shutdown()


@pytest.mark.parametrize("address", [None, "auto", "127.0.0.1:6379", "ray://head-node.lab:10001", "[::1]:6379"])
def test_good_addresses(address):
    assert check_address(address) == address


def test_ray_missing_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)   # import ray now raises ImportError
    with pytest.raises(ExecutorError, match=r"needs Ray.*pip install -e '\.\[ray\]'"):
        make_executor("ray", 1)


def test_collect_command_line_errors(tmp_path, capsys):
    base = ["collect", "--system", "cartpole", "--out", str(tmp_path / "d.npz"), "--starts", "1"]
    with pytest.raises(SystemExit) as exit_info:
        main(base + ["--executor", "dask"])
    assert exit_info.value.code == 2 and "invalid choice: 'dask'" in capsys.readouterr().err
    assert main(base + ["--executor", "ray", "--address", "nonsense"]) == 2
    assert "--address 'nonsense': expected auto" in capsys.readouterr().err
    assert main(base + ["--address", "auto"]) == 2
    assert "--address is for --executor ray" in capsys.readouterr().err
    assert not (tmp_path / "d.npz").exists()
