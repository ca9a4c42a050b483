"""The MPC node's per-state rules and the blender's answer rules (``control.realtime``), on clocks of the test's own."""
import numpy as np
import pytest

from quattro_ros.control.realtime import (LATE_MIN_SOLVES, MAX_STALE_PERIODS, STALE_PERIODS, AnswerGate, Restart,
                                          StateGate, answer_timeout, late_solves)


class Clock:
    def __init__(self, t=0.0):
        self.t = t

    def __call__(self):
        return self.t


@pytest.fixture()
def gate():
    wall, clock = Clock(1000.0), Clock(5.0)
    g = StateGate(delay_window=3, wall=wall, clock=clock)
    g.wall_clock, g.mono = wall, clock
    return g


X = np.zeros(4)


def test_a_states_age_is_its_delay_less_the_smallest_lately_so_a_clock_offset_cancels(gate):
    gate.take(X, 0.01, sent=1000.0 - 7.0, taken=5.0)      # the sender's clock runs 7 s behind ours
    assert gate.latest.waited == pytest.approx(0.0) and gate.stale(0.2) is None
    gate.take(X, 0.02, sent=1000.0 - 7.5, taken=5.0)      # this one waited 0.5 s more
    assert gate.latest.waited == pytest.approx(0.5)
    assert gate.stale(0.2) == pytest.approx(0.5) and gate.stale(0.6) is None
    gate.mono.t = 5.3                                     # a timer solving it later: older still
    assert gate.age() == pytest.approx(0.8)


def test_the_smallest_delay_is_over_the_window_only(gate):
    gate.take(X, 0.0, sent=1000.0 - 1.0, taken=5.0)      # an early fast sample
    for k in range(3):                                    # the window (3) has moved past it
        gate.take(X, 0.01 * k, sent=1000.0 - 3.0, taken=5.0)
    assert gate.latest.waited == pytest.approx(0.0)


def test_a_gap_in_state_time_or_on_the_clock_or_a_clock_going_back_drops_the_warm_start(gate):
    state = gate.take(X, 1.0, sent=1000.0, taken=5.0)
    assert gate.restart(1.0, 0.2) is None                 # nothing solved yet: nothing to drop
    gate.solved(state)
    assert gate.restart(1.15, 0.2) is None
    assert gate.restart(1.25, 0.2) is Restart.GAP         # 0.25 s of state time later
    assert gate.restart(0.5, 0.2) is Restart.GAP          # a restarted simulator
    gate.mono.t = 5.0 + 0.9
    assert gate.restart(1.01, 0.2) is None                # the clock allows max(stale_timeout, 1 s)
    gate.mono.t = 5.0 + 1.1
    assert gate.restart(1.01, 0.2) is Restart.GAP


def test_a_plant_reset_restarts_once_and_wins_over_a_gap(gate):
    gate.solved(gate.take(X, 1.0, sent=1000.0, taken=5.0))
    gate.plant_reset()
    assert gate.restart(9.0, 0.2) is Restart.RESET
    assert gate.restart(1.01, 0.2) is None


def test_callback_time_is_from_the_take(gate):
    state = gate.take(X, 1.0, sent=1000.0, taken=5.0)
    gate.mono.t = 5.004
    assert gate.since_taken_ms(state) == pytest.approx(4.0)


def test_late_solves_warn_past_five_percent_once_the_window_has_enough():
    period = 10.0
    assert late_solves([20.0] * 10, period) == (10, False)                   # a slow start alone
    ms = [5.0] * 95 + [10.0] + [15.0] * 4                                    # at the period is not over it
    assert late_solves(ms, period) == (4, False)
    assert late_solves(ms + [10.1] * 2, period) == (6, True)
    assert late_solves([], period) == (0, False)
    assert LATE_MIN_SOLVES == 100


def test_the_answer_timeout_defaults_and_is_capped():
    period = 0.01
    assert answer_timeout(0.0, period) == (pytest.approx(STALE_PERIODS * period), False)
    assert answer_timeout(0.015, period) == (0.015, False)
    assert answer_timeout(MAX_STALE_PERIODS * period + 1e-7, period)[1] is False      # within the tolerance
    assert answer_timeout(0.1, period) == (pytest.approx(MAX_STALE_PERIODS * period), True)


def test_an_answer_acts_within_stale_timeout_of_state_time_either_way():
    g = AnswerGate(clock=Clock())
    assert g.usable(0.1, 0.02) is None and g.age(0.1) is None
    u = np.array([1.0])
    g.arrived(0.26, u)
    assert g.answers(0.26) and not g.answers(None) and not g.answers(0.27)
    assert g.answers(0.28 - 0.02)                            # float stamps: the same instant
    assert g.usable(0.28, 0.02) is u                         # 0.28 - 0.26 > 0.02 by rounding only
    assert g.usable(0.29, 0.02) is None
    assert g.usable(0.25, 0.02) is u                         # an answer newer than the state in hand
    assert g.age(0.29) == pytest.approx(0.03)


def test_unstamped_states_use_the_answers_arrival_on_the_clock():
    clock = Clock(10.0)
    g = AnswerGate(clock=clock)
    g.arrived(0.0, np.array([1.0]))
    clock.t = 10.019
    assert g.usable(0.0, 0.02) is not None
    clock.t = 10.021
    assert g.usable(0.0, 0.02) is None


def test_lockstep_waits_for_a_first_answer_then_while_answers_are_fresh_or_keep_coming():
    clock = Clock(0.0)
    g = AnswerGate(clock=clock)
    g.state(1.0)
    g.state(5.0)                                             # the first state seen counts
    assert g.worth_waiting(1.02, 0.02, 0.5) and not g.worth_waiting(1.03, 0.02, 0.5)
    g.arrived(1.0, np.array([0.0]))
    assert g.worth_waiting(1.02, 0.02, 0.5)
    clock.t = 0.4
    assert g.worth_waiting(9.0, 0.02, 0.5)                   # old, but it arrived within one mpc_wait
    clock.t = 0.6
    assert not g.worth_waiting(9.0, 0.02, 0.5)
