"""Building a native shared library into a cache: the steps the HLS kernel's C simulation
(``inference.fpga.build``) and the MuJoCo rollout library (``sim_bridge.compiled_rollout``) share.

Each builder keys its cache folder by a hash of everything that goes into the library and reuses
what is there; :func:`compile_into` makes the build safe for concurrent builders of the same key.
"""
from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path


def cache_root(env: str, name: str) -> Path:
    """``$env``, else ``$XDG_CACHE_HOME/quattro_ros/<name>`` (default ``~/.cache/quattro_ros/<name>``)."""
    if os.environ.get(env):
        return Path(os.environ[env])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "quattro_ros" / name


def compiler_version(compiler: str, what: str, error: type[Exception]) -> str:
    """``compiler --version`` (part of a cache key); ``error`` when the compiler does not run."""
    try:
        return subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        raise error(f"the {what} {compiler} does not run: {exc}") from exc


def compile_into(lib: Path, command, what: str, error: type[Exception], timeout: float) -> Path:
    """Run the compiler line ``command(out)`` and move the library it wrote at ``out`` to ``lib``.

    ``out`` is a private temporary file beside ``lib``, renamed into place only once the compiler
    succeeded, so a concurrent builder never loads half a library. The command line is kept in
    ``build_command.txt`` beside it. ``error`` (with the compiler's stderr) when it fails or times out.
    """
    lib.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=lib.parent)
    os.close(fd)
    cmd = command(tmp)
    (lib.parent / "build_command.txt").write_text(" ".join(cmd) + "\n")
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        os.unlink(tmp)
        raise error(f"compiling {what} timed out after {timeout:g} s: {' '.join(cmd)}") from exc
    except (OSError, subprocess.SubprocessError) as exc:
        os.unlink(tmp)
        raise error(f"compiling {what} failed to run: {exc}") from exc
    if proc.returncode != 0:
        os.unlink(tmp)
        raise error(f"compiling {what} failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}")
    os.replace(tmp, lib)
    return lib
