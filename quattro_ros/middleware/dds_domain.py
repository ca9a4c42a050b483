"""Cyclone DDS domains and participants, kept on this machine unless told otherwise.

Unless ``CYCLONEDDS_URI`` is set, every participant this package creates
joins a domain configured from :data:`.loopback.LOOPBACK_CONFIG` (loopback
only, multicast off). With ``CYCLONEDDS_URI`` set, that configuration is used
untouched.

The domain id comes from the argument, else ``ROS_DOMAIN_ID``, else 0.
"""
from __future__ import annotations

import os
import threading

from cyclonedds.domain import Domain, DomainParticipant

from .loopback import LOOPBACK_CONFIG, MAX_PARTICIPANTS  # noqa: F401 - MAX_PARTICIPANTS: part of this API

_lock = threading.Lock()
_domains: dict[int, Domain] = {}


def domain_id_from_env(domain_id: int | None = None) -> int:
    if domain_id is None:
        text = os.environ.get("ROS_DOMAIN_ID", "").strip()
        domain_id = int(text) if text else 0
    if not 0 <= int(domain_id) <= 232:
        raise ValueError(f"ROS domain id must be in 0..232, got {domain_id}")
    return int(domain_id)


def configured_domains() -> set[int]:
    """The domain ids this process has configured: Cyclone configures a domain once per process, so
    code that brings its own configuration (a test's independent participant) must pick another."""
    with _lock:
        return set(_domains)


def participant(domain_id: int | None = None) -> DomainParticipant:
    """A new participant on ``domain_id`` (see the module docstring for the configuration)."""
    domain_id = domain_id_from_env(domain_id)
    with _lock:
        if not os.environ.get("CYCLONEDDS_URI") and domain_id not in _domains:
            _domains[domain_id] = Domain(domain_id, LOOPBACK_CONFIG)
    return DomainParticipant(domain_id)


def delete_entity(entity) -> None:
    """Delete a DDS entity now rather than at garbage collection (cyclonedds-python keeps a registry)."""
    ref = getattr(entity, "_ref", None)
    if ref is not None and ref in entity._entities:
        del entity._entities[ref]
        entity._delete(ref)


def participants_on(domain_id: int, wait: float) -> int:
    """How many DDS participants other than a probe of ours are on ``domain_id`` (listens up to
    ``wait`` s; on loopback an existing participant answers a new one's announcement in ~30 ms).

    A domain this process has not configured yet is configured for the probe alone and deleted after
    it: probing many domains (``pick_free_domain``) leaves none of them configured (each with its
    threads and sockets), and the one picked can still be configured otherwise (a test's own reader)."""
    import contextlib
    import time

    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsParticipant

    domain_id = domain_id_from_env(domain_id)
    with contextlib.ExitStack() as stack:
        stack.enter_context(_lock)
        if os.environ.get("CYCLONEDDS_URI") or domain_id in _domains:
            stack.close()                              # the process's own configuration: keep it
            dp = participant(domain_id)
        else:                                          # the lock stays held: nobody configures it meanwhile
            own = Domain(domain_id, LOOPBACK_CONFIG)
            stack.callback(delete_entity, own)
            dp = DomainParticipant(domain_id)
        try:
            reader = BuiltinDataReader(dp, BuiltinTopicDcpsParticipant)
            me, seen = dp.guid, set()
            deadline = time.monotonic() + wait
            while True:
                seen.update(s.key for s in reader.read(N=64) if s.key != me)
                if seen or time.monotonic() >= deadline:
                    return len(seen)
                time.sleep(0.02)
        finally:
            delete_entity(dp)
