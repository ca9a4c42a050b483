"""Where ``quattro collect`` and ``quattro sweep`` run their jobs: ``local`` or ``ray``.

An executor maps a module-level function over a list of jobs and yields the
results in job order, whatever order they finish in. A job is a plain
description (tuples, dicts, arrays) that holds everything the function needs,
its seed included, so a result depends on the job alone, never on which
worker ran it or what that worker ran before: the two executors give
identical results.

- ``local``: a pool of ``workers`` spawned processes (one worker runs the jobs
  in this process, with no pool to start);
- ``ray``: one Ray task per job. With no ``address`` a Ray is started for the
  run with ``num_cpus = workers`` and shut down after it (or this process's
  Ray is used if one is already running); ``auto`` joins the cluster that
  ``ray start`` runs on this machine, ``host:port`` a cluster's head (its GCS
  port, 6379 by default) and ``ray://host:port`` a head's Ray Client server
  (port 10001 by default). Ray is an optional extra: ``pip install -e '.[ray]'``.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import re
import sys
from typing import Callable, Iterable, Iterator

EXECUTORS = ("local", "ray")
# Ray's own switch for a single-machine Ray: off, Ray binds and talks on 127.0.0.1, where by default it
# uses the host's network address even for a Ray of one process tree. Ray reads it when it is imported,
# and the processes it starts inherit it.
RAY_LOCAL_ONLY = ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
RAY_INSTALL = "pip install -e '.[ray]' (or pip install 'ray[default]')"
_ADDRESS = re.compile(r"(?:ray://)?(?:[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\]):(\d{1,5})")


class ExecutorError(Exception):
    """An executor could not be made: unknown name, bad address, Ray missing or unreachable."""


def check_address(address: str | None) -> str | None:
    """``address`` if it is ``None``, ``auto``, ``host:port`` or ``ray://host:port``; ExecutorError otherwise."""
    if address is None or address == "auto":
        return address
    match = _ADDRESS.fullmatch(address)
    if not match or not 0 < int(match.group(1)) < 65536:
        raise ExecutorError(f"--address {address!r}: expected auto, host:port (a Ray head's GCS address, e.g. "
                            f"127.0.0.1:6379) or ray://host:port (its Ray Client server, e.g. ray://head:10001)")
    return address


class _Executor:
    """``with make_executor(...) as ex:`` closes it (the pool, the Ray started for the run) on the way out."""

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(abort=exc_type is not None)


class LocalExecutor(_Executor):
    """Spawned worker processes (spawn: no state forked from the caller), or this process for one worker."""

    name = "local"

    def __init__(self, workers: int):
        self.workers = workers
        self._pool = mp.get_context("spawn").Pool(workers) if workers > 1 else None

    def imap(self, fn: Callable, jobs: Iterable) -> Iterator:
        if self._pool is None:
            return map(fn, jobs)
        return self._pool.imap(fn, jobs)

    def close(self, abort: bool = False) -> None:
        """Wait for the workers to finish; ``abort`` (a job failed, ^C) stops them instead."""
        if self._pool is not None:
            if abort:
                self._pool.terminate()
            else:
                self._pool.close()
            self._pool.join()
            self._pool = None

    def describe(self) -> dict:
        return {"executor": self.name, "workers": self.workers}


class RayExecutor(_Executor):
    """One Ray task per job, each asking for ``cpus_per_job`` CPUs of the cluster."""

    name = "ray"

    def __init__(self, workers: int, address: str | None = None, cpus_per_job: float = 1):
        if address is None and "ray" not in sys.modules:
            os.environ.setdefault(*RAY_LOCAL_ONLY)      # the local Ray stays on loopback
        try:
            import ray
        except ImportError as exc:
            raise ExecutorError(f"--executor ray needs Ray, which is not installed ({exc}); install it with "
                                f"{RAY_INSTALL}") from exc
        self._ray, self.address, self.cpus_per_job, self._refs = ray, address, cpus_per_job, []
        self._owned = not ray.is_initialized()   # a Ray this process already runs (a test's) is left running
        if self._owned:
            try:
                if address is None:
                    # "local": a new Ray even where `ray start` runs one (that one is --address auto)
                    ray.init(address="local", num_cpus=workers, include_dashboard=False, logging_level="warning")
                else:
                    ray.init(address=address, logging_level="warning")
            except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
                where = f"the Ray cluster at {address}" if address else "a local Ray"
                raise ExecutorError(f"--executor ray: could not start or join {where}: {exc}") from exc
        self.cluster_cpus = float(ray.cluster_resources().get("CPU", 0))
        if self.cluster_cpus < cpus_per_job:
            self.close()
            raise ExecutorError(f"--executor ray: each job needs {cpus_per_job:g} CPUs, the cluster has "
                                f"{self.cluster_cpus:g}")

    def imap(self, fn: Callable, jobs: Iterable) -> Iterator:
        task = self._ray.remote(num_cpus=self.cpus_per_job, max_retries=0)(fn)
        self._refs = [task.remote(job) for job in jobs]   # all submitted now; Ray schedules them on free CPUs
        return (self._ray.get(ref) for ref in self._refs)

    def close(self, abort: bool = False) -> None:
        """Disconnect; ``abort`` (a job failed, ^C) first cancels the jobs still queued or running."""
        if abort and self._ray.is_initialized():
            for ref in self._refs:
                self._ray.cancel(ref, force=True)
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()   # stops the Ray started for the run, or disconnects from a cluster

    def describe(self) -> dict:
        started = "a local Ray started for the run" if self._owned else "the Ray this process was running"
        return {"executor": self.name, "address": self.address or started,
                "cluster_cpus": self.cluster_cpus, "cpus_per_job": self.cpus_per_job}


def make_executor(name: str, workers: int, address: str | None = None, cpus_per_job: float = 1):
    """The executor called ``name``; ExecutorError for an unknown name or an option it does not take."""
    if name not in EXECUTORS:
        raise ExecutorError(f"unknown executor {name!r}; choose from {', '.join(EXECUTORS)}")
    if workers < 1:
        raise ExecutorError(f"--workers must be >= 1, got {workers}")
    if name == "local":
        if address is not None:
            raise ExecutorError("--address is for --executor ray; the local executor runs on this machine")
        return LocalExecutor(workers)
    return RayExecutor(workers, check_address(address), cpus_per_job)


def add_arguments(parser, default_workers: int) -> None:
    """``--executor``, ``--address`` and ``--workers``, the same for every command that runs jobs."""
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help="local (a process pool, default) or ray (one Ray task per job)")
    parser.add_argument("--address", default=None,
                        help="with --executor ray: auto (the cluster `ray start` runs here), host:port (a head's "
                             "GCS) or ray://host:port (Ray Client); default: a local Ray started for the run")
    parser.add_argument("--workers", type=int, default=default_workers,
                        help="local: processes; ray without --address: CPUs of the Ray started for the run")
