"""Write benchmark results into BENCHMARKS.md between per-suite markers, with the machine."""
from __future__ import annotations

import os
import platform
import re
import time
from pathlib import Path

HEADER = ("# Benchmarks\n\nEvery table here is written by one of the project's commands (`quattro bench ...`, "
          "`quattro sweep`,\n`python -m quattro_ros.bench.mujoco_tf`); the command is above each table.\n")


def machine() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for mod in ("numpy", "numba", "scipy", "mujoco", "torch", "onnxruntime"):
        try:
            versions[mod] = __import__(mod).__version__
        except Exception:  # optional packages: report what is there
            pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), **versions}


def load_average() -> float | None:
    """The 1-minute load average (other work on the shared cores), or None where unknown."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def machine_line(info: dict) -> str:
    libs = ", ".join(f"{k} {info[k]}" for k in ("numpy", "numba", "mujoco", "torch", "onnxruntime") if k in info)
    line = f"Machine: {info['cpu']}, {info['cores']} cores, Python {info['python']}; {libs}."
    if info.get("load_start") is not None and info.get("load_end") is not None:
        line += f" Load average (1 min) {info['load_start']} at the start of the run, {info['load_end']} at its end."
    return line


def utc_now() -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())


def stamp_start(run_key=None) -> dict:
    """The start of one row or part: its run, the UTC time and the 1-minute load average."""
    return {"run": run_key, "utc_start": utc_now(), "load_start": load_average()}


def stamp_end(stamp: dict) -> dict:
    return {**stamp, "utc_end": utc_now(), "load_end": load_average()}


def write_section(suite: str, body: str, path: Path = Path("BENCHMARKS.md")) -> Path:
    """Replace (or append) the section of ``suite`` in BENCHMARKS.md."""
    start, end = f"<!-- bench:{suite}:start -->", f"<!-- bench:{suite}:end -->"
    text = path.read_text() if path.exists() else HEADER
    block = f"{start}\n{body.strip()}\n{end}"
    pattern = re.compile(re.escape(start) + ".*?" + re.escape(end), re.S)
    text = pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    path.write_text(text)
    return path
