"""``quattro_ros.shared_library.compile_into``: a library appears whole or not at all (a shell stands in
for the compiler)."""
from __future__ import annotations

import pytest

from quattro_ros.shared_library import cache_root, compile_into


class Refused(RuntimeError):
    pass


def test_a_build_that_succeeds_lands_at_the_library_path(tmp_path):
    lib = tmp_path / "cache" / "key" / "libx.so"
    out = compile_into(lib, lambda tmp: ["sh", "-c", f"printf built > {tmp}"], "x.c", Refused, timeout=30)
    assert out == lib and lib.read_text() == "built"
    assert sorted(p.name for p in lib.parent.iterdir()) == ["build_command.txt", "libx.so"]
    assert (lib.parent / "build_command.txt").read_text().startswith("sh -c printf built > ")


@pytest.mark.parametrize("command, message", [
    (["sh", "-c", "echo bad flag >&2; exit 1"], r"compiling x\.c failed \(sh -c .*\):\nbad flag"),
    (["sh", "-c", "sleep 5"], r"compiling x\.c timed out after 0\.2 s"),
    (["/nonexistent/cc"], r"compiling x\.c failed to run"),
])
def test_a_build_that_fails_leaves_no_library_and_no_temporary_file(tmp_path, command, message):
    lib = tmp_path / "libx.so"
    with pytest.raises(Refused, match=message):
        compile_into(lib, lambda tmp: command, "x.c", Refused, timeout=0.2)
    assert [p.name for p in tmp_path.iterdir()] == ["build_command.txt"]


def test_the_cache_root_is_the_variable_else_the_xdg_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("QUATTRO_X_CACHE", str(tmp_path / "mine"))
    assert cache_root("QUATTRO_X_CACHE", "x") == tmp_path / "mine"
    monkeypatch.delenv("QUATTRO_X_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root("QUATTRO_X_CACHE", "x") == tmp_path / "xdg" / "quattro_ros" / "x"
