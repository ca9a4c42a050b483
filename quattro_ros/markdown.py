"""A markdown table, as BENCHMARKS.md, ``quattro sweep``'s sweep.md and the reports print them."""
from __future__ import annotations


def table(headers, rows) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)
