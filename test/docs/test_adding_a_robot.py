"""docs/adding_a_robot.md's example, run as the doc writes it: its MJCF and task file saved as the doc
names them, then its first ``quattro sim`` command."""
from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "adding_a_robot.md"


def blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


def test_the_docs_robot_runs_as_written(tmp_path, monkeypatch, capsys):
    from quattro_ros.cli import main

    text = DOC.read_text()
    (tmp_path / "arm.xml").write_text(blocks(text, "xml")[0])
    (tmp_path / "arm.yaml").write_text(blocks(text, "yaml")[0])
    command = next(line for line in blocks(text, "bash")[0].splitlines() if line.startswith("quattro sim"))
    monkeypatch.chdir(tmp_path)
    assert main(shlex.split(command)[1:]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["success"], summary
    assert summary["residual_norms"]["hand_pos"] < 0.01
    assert summary["system"] == "arm" and summary["derivatives"] == "mujoco"
