"""The lockstep rollout bench: every configuration solves the same states and commands the same u,
and its counts add up."""
import numpy as np

from quattro_ros.bench import rollouts
from quattro_ros.systems import get_system


def test_lockstep_configurations_agree_and_count_their_rollouts():
    system = get_system("cartpole")
    out = rollouts.run("cartpole", system.start[None], 0.2, names=("before", "after"))
    assert set(out) == {"before", "after"}
    before, after = out["before"], out["after"]
    assert before["solves"] == after["solves"] == 20
    assert before["rollouts"] == "python" and before["mj_timers"] and after["rollouts"] == "compiled"
    assert before["rollouts_per_solve"] == after["rollouts_per_solve"] >= 1.0
    assert before["speedup_total"] == 1.0 and after["speedup_total"] > 0
    assert 0.0 < after["rollout_share"] < 1.0
    assert np.isfinite(after["ms_per_rollout"])
    assert any("after" in line for line in rollouts.summary_lines(out))


PENDULUM = """<mujoco><option timestep="0.01"/><worldbody><body name="link" pos="0 0 1">
<joint name="swing" type="hinge" axis="0 1 0"/><geom type="capsule" fromto="0 0 0 0 0 0.5" size="0.03" mass="1"/>
</body></worldbody><actuator><motor name="torque" joint="swing" ctrlrange="-8 8"/></actuator></mujoco>"""


def test_a_task_robot_uses_its_task_files_settings(tmp_path):
    import yaml

    from quattro_ros.assembly.factory import resolve_system
    from sim_bridge.task import load_task

    (tmp_path / "pendulum.xml").write_text(PENDULUM)
    task = {"mjcf": "pendulum.xml", "goal": {"qpos": [0.0]}, "start": {"qpos": [0.2]},
            "mpc": {"fd_scheme": "forward", "recycle_every": 1, "derivatives": "mujoco"}}
    (tmp_path / "task.yaml").write_text(yaml.safe_dump(task))
    s = load_task(tmp_path / "task.yaml")
    base = rollouts.base_keywords(s)
    assert (base["fd_scheme"], base["recycle_every"], base["recycle_steps"]) == ("forward", 1, 1)   # 1: the solver's
    quadrotor = rollouts.base_keywords(resolve_system("quadrotor"))      # config/quadrotor_mujoco.yaml's
    assert (quadrotor["recycle_every"], quadrotor["recycle_steps"], quadrotor["fd_scheme"]) == (1, 3, "forward")
    assert rollouts.base_keywords(resolve_system("quadrotor"), params=["recycle_steps:=2"])["recycle_steps"] == 2
