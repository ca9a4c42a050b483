"""Learned gains for a task robot: collect and train on a task file, and a model card that loads
only for that task (the double pendulum's MJCF ships with Gymnasium)."""
import json
import logging
import pickle
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium", reason="robots/double_pendulum.yaml's MJCF ships with gymnasium")

from quattro_ros import cli  # noqa: E402
from quattro_ros.assembly.factory import make_mpc, make_policy, make_predictor  # noqa: E402
from quattro_ros.control import SolverSettings  # noqa: E402
from quattro_ros.control.predictor import PredictorError  # noqa: E402
from quattro_ros.systems import get_system  # noqa: E402
from quattro_ros.tools.collect import collect_jobs, make_starts, task_ranges  # noqa: E402
from sim_bridge.task import load_task  # noqa: E402

TASK = Path(__file__).resolve().parents[2] / "robots" / "double_pendulum.yaml"


def settings(system):
    return SolverSettings(horizon=system.default_horizon, prompt_len=system.default_prompt_len, solver="ilqr_tf")


def variant(folder: Path, name: str = "double_pendulum.yaml", ctrl: str = "0.07") -> Path:
    """The task file with another control weight (another task), in ``folder`` (its MJCF is a
    package:// path, found from anywhere)."""
    text = TASK.read_text()
    assert "ctrl: 0.05" in text
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text.replace("ctrl: 0.05", f"ctrl: {ctrl}"))
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """(data, checkpoint): 2 starts of 0.2 s collected on the task, a tiny model trained 3 steps on them."""
    tmp = tmp_path_factory.mktemp("task_model")
    data, out = tmp / "dp.npz", tmp / "model"
    assert cli.main(["collect", "--system", str(TASK), "--out", str(data), "--starts", "2", "--duration", "0.2",
                     "--workers", "1", "--seed", "1"]) == 0
    assert cli.main(["train", "--system", str(TASK), "--data", str(data), "--out", str(out), "--d-model", "16",
                     "--nhead", "2", "--ff", "32", "--layers", "1", "--epochs", "1", "--max-steps", "3",
                     "--val-fraction", "0.5", "--threads", "1", "--no-progress"]) == 0
    return data, out


def test_collect_on_a_task_records_it(trained):
    data, _ = trained
    system = load_task(TASK)
    side = json.loads(Path(str(data) + ".json").read_text())
    assert side["system"] == "double_pendulum" and side["derivatives"] == "mujoco"
    assert side["task"] == {"path": str(TASK), "fingerprint": system.fingerprint}
    assert side["ranges"] == {"position": 0.1, "velocity": 0.0}
    z = np.load(data)
    N = len(z["X"])
    assert N > 10 and z["X"].shape == (N, 41, 6) and z["K"].shape == (N, 40, 1, 6)
    assert set(np.unique(z["start_id"])) == {0, 1}


def test_task_starts_perturb_the_chart_state_about_the_start():
    system = load_task(TASK)
    starts = make_starts(system, 40, seed=0, ranges=task_ranges(0.1, 0.2))
    offset = starts - system.start
    assert starts.shape == (40, 6) and np.abs(offset[:, :3]).max() <= 0.1 and np.abs(offset[:, 3:]).max() <= 0.2
    assert np.abs(offset[:, :3]).max() > 0.09 and np.abs(offset[:, 3:]).max() > 0.18
    at_rest = make_starts(system, 5, seed=0, ranges=task_ranges())
    np.testing.assert_array_equal(at_rest[:, 3:], np.tile(system.start[3:], (5, 1)))
    # A worker gets the task file's path and compiles the robot there.
    job = pickle.loads(pickle.dumps(collect_jobs(system, starts[:1], 0.1, 1, 5)[0]))
    assert job[0] == system.task_path


def test_the_card_names_the_task_and_the_model_loads_for_it(trained):
    _, out = trained
    system = load_task(TASK)
    card = json.loads((out / "model_card.json").read_text())
    assert card["system"] == "double_pendulum" and card["task_fingerprint"] == system.fingerprint
    assert card["task_file"] == str(TASK) and card["data"]["task"]["fingerprint"] == system.fingerprint
    predictor = make_predictor(system, settings(system), model_path=out)
    assert predictor.predict(np.zeros((41, 6)), np.zeros((5, 7))).shape == (35, 7)   # [T - p, m (1 + n)]


def test_a_model_is_refused_for_another_task_and_for_a_built_in_system(trained, tmp_path):
    _, out = trained
    mine, other = load_task(TASK), load_task(variant(tmp_path / "other"))
    assert other.name == mine.name and other.fingerprint != mine.fingerprint
    with pytest.raises(PredictorError) as exc:
        make_predictor(other, settings(other), model_path=out)
    message = str(exc.value)
    assert f"task fingerprint {mine.fingerprint[:12]}" in message and f"task fingerprint {other.fingerprint[:12]}" in message
    assert "retrain it for this task (quattro collect / quattro train --system" in message
    mpc, notes = make_mpc(other, "ilqr_tf", model_path=out)
    assert mpc.predictor is None and len(notes) == 1 and other.fingerprint[:12] in notes[0]
    cartpole = get_system("cartpole")
    with pytest.raises(PredictorError, match="no task \\(a built-in system\\)"):
        make_predictor(cartpole, settings(cartpole), model_path=out)


def test_training_refuses_data_of_another_task(trained, tmp_path, capsys):
    data, _ = trained
    other = variant(tmp_path / "other")
    rc = cli.main(["train", "--system", str(other), "--data", str(data), "--out", str(tmp_path / "m"),
                   "--max-steps", "1", "--no-progress"])
    assert rc == 2 and "collected for task fingerprint" in capsys.readouterr().err


def test_no_model_for_a_task_runs_exact_ilqr_with_one_note(tmp_path, caplog):
    task = variant(tmp_path, name="untrained_pendulum.yaml")
    with caplog.at_level(logging.WARNING, logger="quattro"):
        policy, mpc, notes = make_policy(task, "ilqr_tf", warmup=False)
    assert mpc.predictor is None and notes == [
        f"no trained model for task untrained_pendulum at models/untrained_pendulum: running exact iLQR "
        f"(train one with quattro collect/train --system {task})"]
    assert [r.getMessage() for r in caplog.records] == notes
    assert mpc.solve(mpc.system.start, 0.0).solver == "ilqr"
