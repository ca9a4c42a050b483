"""What ``mpc_node`` keeps of its solves for ``/diagnostics`` and ``record_path``: bounded (``records``)."""
from __future__ import annotations

from quattro_ros.control.realtime import late_solves
from quattro_ros.nodes.records import Record, Ring, RunningMean, percentiles

DIAGNOSTIC_WINDOW = 1000      # solves the diagnostics' percentiles are over
RECORD_LIMIT = 1_000_000      # solves kept for record_path (about 3 h at 100 Hz): a node must not grow
# What record_path holds per solve, one column each.
RECORD_FIELDS = {name: 0 for name in ("t", "solve_ms", "callback_ms", "iterations", "predicted_iterations",
                                      "fallbacks", "recycled_first", "lqr_start", "cost")}


class SolveStats:
    """The node's counters (``counts``, in the diagnostics' order) and the window of its solves."""

    def __init__(self, period_ms: float, record: bool):
        self.period_ms = period_ms
        self.counts = {"solves": 0, "stale_states": 0, "solve_errors": 0, "warm_start_resets": 0, "fallbacks": 0,
                       "recycled_steps": 0, "recycled_first": 0, "lqr_starts": 0, "predicted_iterations": 0,
                       "swaps": 0, "load_failures": 0, "reference_updates": 0}
        self.solve_ms, self.callback_ms = Ring(DIAGNOSTIC_WINDOW), Ring(DIAGNOSTIC_WINDOW)
        self.iterations = RunningMean()
        self.record = Record(RECORD_LIMIT, RECORD_FIELDS) if record else None
        self.phase_sum = {}
        self.last = None

    def add(self, report, t: float, callback_ms: float) -> None:
        """A solve at state time ``t`` (its ``SolveReport``) answered ``callback_ms`` after its state was taken."""
        self.last = report
        c = self.counts
        c["solves"] += 1
        c["fallbacks"] += report.fallbacks
        c["recycled_steps"] += report.recycled_fallbacks    # its published name, read by the benches
        c["recycled_first"] += report.recycled_first
        c["lqr_starts"] += report.lqr_start
        c["predicted_iterations"] += report.predicted_iterations
        self.solve_ms.append(report.solve_ms)
        self.callback_ms.append(callback_ms)
        self.iterations.add(report.iterations)
        if self.record is not None:
            self.record.append(t=t, solve_ms=report.solve_ms, callback_ms=callback_ms, iterations=report.iterations,
                               predicted_iterations=report.predicted_iterations, fallbacks=report.fallbacks,
                               recycled_first=report.recycled_first, lqr_start=report.lqr_start, cost=report.cost)
        for k, v in report.timings_ms.items():
            self.phase_sum[k] = self.phase_sum.get(k, 0.0) + v

    def late(self) -> tuple[int, bool]:
        """(solves of the window over the control period, whether that is worth a warning)."""
        return late_solves(self.solve_ms.values(), self.period_ms)

    def late_message(self) -> str:
        late, size = self.late()[0], len(self.solve_ms)
        return (f"{late} of the last {size} solves took longer than the {self.period_ms:g} ms control period: in "
                "realtime their answers come late (lower max_iterations, add threads, or run lockstep)")

    def values(self) -> dict:
        """The window's percentiles, means and last solve, formatted for ``/diagnostics``."""
        values = {f"solve_ms_{k}": f"{v:.4f}" for k, v in percentiles(self.solve_ms.values()).items()}
        values["solves_over_period"] = self.late()[0]
        values.update({f"callback_ms_{k}": f"{v:.4f}" for k, v in percentiles(self.callback_ms.values()).items()})
        if self.iterations.count:
            values["iterations_mean"] = f"{self.iterations.mean:.3f}"
        if self.counts["solves"]:
            for k, v in self.phase_sum.items():
                values[f"phase_ms_mean[{k}]"] = f"{v / self.counts['solves']:.4f}"
        if self.last is not None:
            values.update(cost_last=f"{self.last.cost:.6g}", iterations_last=self.last.iterations,
                          solve_ms_last=f"{self.last.solve_ms:.4f}")
        return values
