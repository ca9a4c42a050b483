"""What an MPC on a live state stream decides per state, without any middleware.

:class:`StateGate` holds the newest state taken and answers, per solve: is it
still fresh enough to solve (the freshness gate), and does the warm start still
belong to it (the gap rule). :func:`late_solves` is the late-solve rule of the
diagnostics. ``mpc_node`` calls them per state; tests drive them with their own
clocks.

A state's age is measured on the wall clock from its publication (the sender's
timestamp), less the smallest such delay seen recently, so it needs no common
time base: states stamped in simulated time work with or without
``use_sim_time``, and a constant clock offset between hosts cancels out.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from enum import Enum

import numpy as np

DELAY_WINDOW = 1000           # states over which the smallest publication -> take delay is tracked
# More than this share of the window's solves over the control period is a warning: in realtime those answers
# come a period or more late, and on the quadrotor's figure-eight with MuJoCo derivatives such runs were the ones
# that lost the reference, or the vehicle (BENCHMARKS.md, ROS graph).
LATE_SHARE_WARN = 0.05
LATE_MIN_SOLVES = 100         # ... once that many are in the window: not for the first (cold, slow) solves alone


@dataclass(frozen=True)
class TakenState:
    x: np.ndarray
    stamp: float              # the state's own time (0 for unstamped states)
    waited: float             # s from its publication to its take, less the smallest such delay lately
    taken: float              # the gate's clock when it was taken


class Restart(Enum):
    """Why the warm start is dropped before a solve."""

    RESET = "reset"           # the plant was reset
    GAP = "gap"               # the last solve is too long ago, or the states' clock went back


class StateGate:
    """``wall``: the clock the senders' timestamps are on (``time.time``); ``clock``: a monotonic clock
    for ages measured here (``time.perf_counter``)."""

    def __init__(self, delay_window: int = DELAY_WINDOW, wall=time.time, clock=time.perf_counter):
        self.wall, self.clock = wall, clock
        self._delays = deque(maxlen=delay_window)
        self.latest: TakenState | None = None
        self.reset_pending = False
        self._last_solved = None      # (stamp, clock()) of the last state solved

    def take(self, x, stamp: float, sent: float, taken: float) -> TakenState:
        """The state ``x`` published at ``sent`` (wall clock) and taken at ``taken`` (``clock``) is the newest."""
        # How long this sample waited: publication -> now on the wall clock, less the smallest delay seen
        # lately (transport latency and any clock offset between the hosts).
        delay = self.wall() - sent
        self._delays.append(delay)
        self.latest = TakenState(x, stamp, delay - min(self._delays), taken)
        return self.latest

    def age(self) -> float:
        """s the newest state has waited by now: a timer solves it again and again, older each time."""
        return self.latest.waited + self.clock() - self.latest.taken

    def stale(self, stale_timeout: float) -> float | None:
        """The newest state's age when it waited longer than ``stale_timeout`` (not to be solved), else None."""
        age = self.age()
        return age if age > stale_timeout else None

    def plant_reset(self) -> None:
        """The plant was reset: the plan from its old state is worthless."""
        self.reset_pending = True

    def restart(self, stamp: float, stale_timeout: float) -> Restart | None:
        """Whether the solve of the state stamped ``stamp`` must drop the warm start, and why (once per reset).

        A gap: the last solve was more than ``stale_timeout`` ago in state time, or more than
        ``max(stale_timeout, 1 s)`` ago on the clock, or the states' clock went back (a restarted
        simulator). The controller's own shift drops a plan that does not reach the state's time; a gap
        also drops the derivatives and refresh counts that came with it."""
        if self.reset_pending:
            self.reset_pending = False
            return Restart.RESET
        if self._last_solved is None:
            return None
        last_stamp, last_clock = self._last_solved
        if (stamp - last_stamp > stale_timeout or stamp < last_stamp
                or self.clock() - last_clock > max(stale_timeout, 1.0)):
            return Restart.GAP
        return None

    def solved(self, state: TakenState) -> None:
        """``state`` was solved: the warm start is its plan from now on."""
        self._last_solved = (state.stamp, self.clock())

    def since_taken_ms(self, state: TakenState) -> float:
        return (self.clock() - state.taken) * 1e3


def late_solves(solve_ms, period_ms: float) -> tuple[int, bool]:
    """(how many of ``solve_ms`` outlasted the control period, whether that is worth a warning)."""
    solve_ms = np.asarray(solve_ms)
    late = int(np.count_nonzero(solve_ms > period_ms))
    return late, bool(solve_ms.size >= LATE_MIN_SOLVES and late > LATE_SHARE_WARN * solve_ms.size)


# The blender's side of the contract: which MPC answer may act on the state in hand.
# A command applied a few periods after the state it was solved for is open loop for those periods; much
# later than that, a fast plant (the cart-pole at 100 Hz) is better off with LQR on the current state.
STALE_PERIODS = 2
# The oldest answer the blender ever blends, in control periods, whatever stale_timeout asks: a larger
# stale_timeout is cut to this (with a warning). With stale_timeout 0.1 s (10 periods) the cart-pole fell from
# its default start when the MPC, answering 4 to 7 periods late on two busy cores, was killed after 3 answers:
# its last answer, for a state the pole had swung through, acted 7 more periods open loop (bench faults,
# "by hand"). Offline, in MuJoCo from six starts up to 0.5 rad (iLQR-TF answering 0 to N periods late, killed
# after 1 to 15 answers or not at all), answers blended up to 2 periods old never dropped the pole; up to 3
# did once from 0.5 rad (an MPC 2 periods late, not killed), up to 4 from 0.5 rad, up to 5 from the default start.
MAX_STALE_PERIODS = 2
# Stamps arrive as float seconds: 0.28 - 0.26 is 0.020000000000000018, and a wall-clock stamp near 1.8e9 s
# carries about 2e-7 s of rounding. Stamps this close are the same instant (a solution answers the state whose
# stamp it carries), and an age this much over stale_timeout is still within it.
STAMP_TOLERANCE_S = 1e-6


def answer_timeout(value: float, period: float) -> tuple[float, bool]:
    """(the blender's stale_timeout in force for a requested ``value``, whether it was cut): 0 stands for
    ``STALE_PERIODS`` control periods, and more than ``MAX_STALE_PERIODS`` is cut to that."""
    if not value:
        return STALE_PERIODS * period, False
    cap = MAX_STALE_PERIODS * period
    if value > cap + STAMP_TOLERANCE_S:
        return cap, True
    return value, False


@dataclass(frozen=True)
class Answer:
    stamp: float              # the stamp of the state it answers
    u: np.ndarray
    arrival: float            # the gate's clock when it arrived


class AnswerGate:
    """The newest MPC answer, and whether it may act on the state stamped ``stamp``. ``clock``: monotonic, for
    unstamped states (stamp 0), whose answers act while they arrived at most ``stale_timeout`` ago."""

    def __init__(self, clock=time.monotonic):
        self.clock = clock
        self.answer: Answer | None = None
        self.first_stamp = None           # of the first state seen

    def state(self, stamp: float) -> None:
        if self.first_stamp is None:
            self.first_stamp = stamp

    def arrived(self, stamp: float, u) -> None:
        self.answer = Answer(stamp, u, self.clock())

    def answers(self, stamp) -> bool:
        """Whether the newest answer is the one for the state stamped ``stamp`` (None: no state yet)."""
        return self.answer is not None and stamp is not None and abs(self.answer.stamp - stamp) <= STAMP_TOLERANCE_S

    def age(self, stamp: float) -> float | None:
        """How much older the state the newest answer answers is than ``stamp`` (None: no answer)."""
        return None if self.answer is None else stamp - self.answer.stamp

    def usable(self, stamp: float, stale_timeout: float):
        """The MPC's command for the state stamped ``stamp``, or None when LQR must act alone."""
        a = self.answer
        if a is None:
            return None
        if stamp > 0:
            # Same time base on both sides (the states' stamps); a solution newer than the state in hand
            # answers a state this node has not taken yet: just as fresh.
            return a.u if abs(stamp - a.stamp) <= stale_timeout + STAMP_TOLERANCE_S else None
        # Unstamped states (stamp 0) give no state time to compare: the solution's age on this clock.
        return a.u if self.clock() - a.arrival <= stale_timeout else None

    def worth_waiting(self, stamp: float, stale_timeout: float, mpc_wait: float) -> bool:
        """Lockstep: whether to wait up to ``mpc_wait`` for the answer to the state stamped ``stamp``."""
        if self.answer is None:   # no solution yet: wait for the first one during the first stale_timeout
            return stamp - self.first_stamp <= stale_timeout + STAMP_TOLERANCE_S
        # Also while solutions keep arriving (within one mpc_wait of wall time), however old the state they
        # answer: a restarted MPC starts on a state the plant has long left, and if the blender did not wait
        # for it, lockstep would run ahead on LQR at full speed and the MPC could never catch up.
        return (stamp - self.answer.stamp <= stale_timeout + STAMP_TOLERANCE_S
                or self.clock() - self.answer.arrival <= mpc_wait)
