"""Bounded records for nodes that run for days: what a node keeps for its diagnostics, summary or
``record_path`` file never grows with the number of steps.

:class:`Ring` keeps the newest ``capacity`` rows in a preallocated array; :class:`RunningMean`
keeps a count and a sum; :class:`Record` is a ring of rows of named fields, saved one array per field.
"""
from __future__ import annotations

import numpy as np


class Ring:
    """The newest ``capacity`` rows of shape ``row_shape`` (scalars by default), oldest first."""

    def __init__(self, capacity: int, row_shape=(), dtype=float):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self._data = np.zeros((int(capacity), *tuple(row_shape)), dtype=dtype)
        self._next = 0          # where the next row goes
        self.appended = 0       # rows appended in all (also those overwritten since)

    @property
    def capacity(self) -> int:
        return len(self._data)

    def __len__(self) -> int:
        return min(self.appended, self.capacity)

    def append(self, row) -> None:
        self._data[self._next] = row
        self._next = (self._next + 1) % self.capacity
        self.appended += 1

    def values(self, newest: int | None = None) -> np.ndarray:
        """A copy of the kept rows (the newest ``newest`` of them), oldest first."""
        n = len(self) if newest is None else min(int(newest), len(self))
        if n == 0:
            return self._data[:0].copy()
        idx = (self._next - n + np.arange(n)) % self.capacity
        return self._data[idx]

    @property
    def dropped(self) -> int:
        """Rows overwritten because the ring was full."""
        return self.appended - len(self)


class Record:
    """The newest ``capacity`` rows of the named ``fields`` (``{name: width}``, 0 for a scalar field), each
    row appended by name; :meth:`save` writes one array per field (a column, or ``width`` columns)."""

    def __init__(self, capacity: int, fields: dict):
        self._slices, start = {}, 0
        for name, width in fields.items():
            self._slices[name] = start if width == 0 else slice(start, start + width)
            start += max(width, 1)
        self._row = np.zeros(start)
        self.rows = Ring(capacity, (start,))

    def append(self, **values) -> None:
        if values.keys() != self._slices.keys():
            raise KeyError(f"a row has the fields {', '.join(self._slices)}; got {', '.join(values)}")
        for name, where in self._slices.items():
            self._row[where] = values[name]
        self.rows.append(self._row)

    def save(self, path, **extra) -> None:
        """``path`` (.npz): each field over the kept rows, oldest first, ``extra`` and ``dropped``."""
        rows = self.rows.values()
        np.savez(path, **{name: rows[:, where] for name, where in self._slices.items()}, **extra,
                 dropped=self.rows.dropped)


class RunningMean:
    def __init__(self):
        self.count, self.total = 0, 0.0

    def add(self, value: float) -> None:
        self.count += 1
        self.total += float(value)

    @property
    def mean(self) -> float:
        return self.total / self.count if self.count else float("nan")


def percentiles(values) -> dict:
    """p50 / p99 / mean / max of ``values`` (empty dict for none)."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {}
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "mean": float(a.mean()),
            "max": float(a.max())}
