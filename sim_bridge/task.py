"""A robot from its MJCF (or URDF) and a task file: ``load_task(path) -> TaskSystem``.

The MJCF is the only source of the robot's facts: sizes (nq, nv, nu), time step and
integrator (``<option>``), input limits (``ctrlrange``), joint, actuator, site, sensor and
keyframe names. The task file (YAML) says only what to do with it::

    mjcf: acrobot.xml            # relative to the task file; .xml or .urdf
    goal:  {keyframe: upright}   # or {qpos: [...], qvel: [...], ctrl: [...]}
    start: {qpos: [0.1, 0.0]}
    horizon: 50                  # plan steps (of plan_step s)
    plan_step: 0.01              # s per plan step, a multiple of the MJCF's time step (default: it)
    control_period: 0.01         # s between solves, a multiple of the plan step
    weights:
      qpos: {shoulder: 10, elbow: 10}   # a scalar, a list of nv, or joint name -> weight
      qvel: 0.1
      ctrl: 0.01                        # a scalar, a list of nu, or actuator name -> weight
      terminal: lqr                     # or a number: Qf = number x Q (terminal_cost: paper)
    residuals:                   # Gauss-Newton terms on the MJCF's own sensors
      - {sensor: tip_pos, weight: 100, target: [0, 0, 1]}
    success: {residual: 0.02, hold_s: 1.0}   # or state_error: the distance to the goal
    mpc: {fd_scheme: forward, recycle_every: 1}   # defaults of mpc_node's parameters for this robot

``plan_step`` is the MPC's model step, not a fact of the robot: the plant steps the MJCF's own
time step, and the MPC's copy of the model steps ``plan_step`` with the MJCF's integrator (as a
built-in system's ``dt`` does beside its MJCF: the quadrotor plans at 10 ms over a 1 ms plant).
Every key and its default is in ``docs/adding_a_robot.md``. Every mistake is a ``TaskError``
that names the file and the key, raised before anything runs.
"""
from __future__ import annotations

import copy
import hashlib
import importlib.util
import json
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import yaml

from quattro_ros.systems.base import BLEND_THRESHOLDS, InputError, QuadraticCost, System

from .chart import ChartMap

TASK_SUFFIXES = (".yaml", ".yml")
KEYS = {"name", "mjcf", "actuators", "goal", "start", "horizon", "plan_step", "plan_integrator", "control_period",
        "prompt_len",
        "weights", "residuals", "success", "blend", "duration", "path_site", "sensors", "mpc"}
INTEGRATOR_NAMES = {int(mujoco.mjtIntegrator.mjINT_EULER): "euler", int(mujoco.mjtIntegrator.mjINT_RK4): "rk4",
                    int(mujoco.mjtIntegrator.mjINT_IMPLICIT): "implicit",
                    int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST): "implicitfast"}


class TaskError(InputError):
    """A task file (or its MJCF) that cannot describe a robot: names the file and the key."""

    def __init__(self, path, key: str | None, message: str):
        where = f"{path}: {key}: " if key else f"{path}: "
        super().__init__(where + message)
        self.path, self.key = str(path), key


def is_task_path(spec) -> bool:
    """Whether a ``--system`` value names a task file rather than a built-in system."""
    return isinstance(spec, (str, Path)) and Path(spec).suffix.lower() in TASK_SUFFIXES


@dataclass(frozen=True)
class Residual:
    """One residual ``sensor(x) - target`` with weight ``weight``; ``rows``: its sensordata slice."""

    sensor: str
    weight: float
    target: np.ndarray
    rows: tuple[int, int]


@dataclass
class TaskSystem(System):
    """A ``System`` whose facts come from a compiled MuJoCo model and a task file.

    ``x = [dq, qvel]`` in the chart around the goal's qpos (``sim_bridge.chart``);
    ``--x0`` and the wire carry ``qpos, qvel``, converted by ``state_from_mj``.
    """

    task_path: str = ""
    mjcf: str = ""
    origin: np.ndarray = None              # the goal's qpos: the chart's origin
    joint_names: tuple[str, ...] = ()      # every joint in qpos order
    actuator_names: tuple[str, ...] = ()
    residuals: tuple[Residual, ...] = ()
    residual_tol: float | None = None      # success: every residual's norm below this over the hold
    path_site: str | None = None           # the predicted path is published for this site (or body)
    fingerprint: str = ""                  # sha256 of what decides the gains (``_fingerprint``): model cards name it
    mpc_params: dict = field(default_factory=dict)   # the task's mpc: defaults of mpc_node's (and quattro sim's)
    spec: dict = field(default_factory=dict, repr=False)
    _model: mujoco.MjModel | None = field(default=None, repr=False, compare=False)

    def compile(self) -> mujoco.MjModel:
        """A fresh copy of the compiled model (each caller may change its options)."""
        if self._model is None:
            self._model = _compile(Path(self.task_path), self.spec)[0]
        return copy.copy(self._model)

    def state_map(self, model: mujoco.MjModel | None = None) -> ChartMap:
        return ChartMap(model if model is not None else self.compile(), self.origin)

    def state_from_mj(self, qpos, qvel) -> np.ndarray:
        """``x [2 nv]`` from ``qpos [nq]``, ``qvel [nv]`` (the wire's and ``--x0``'s layout)."""
        return self.state_map().from_mj(np.asarray(qpos, float), np.asarray(qvel, float), np.empty(self.n))

    def state_to_mj(self, x) -> tuple[np.ndarray, np.ndarray]:
        m = self.state_map()
        qpos, qvel = np.empty(m.nq), np.empty(m.nv)
        m.to_mj(np.asarray(x, float), qpos, qvel)
        return qpos, qvel

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_model"] = None     # recompiled where it lands (a worker process)
        return state


# ----------------------------------------------------------------------------------------------
# Loading


def load_task(path) -> TaskSystem:
    """Read, check and compile a task file; raise ``TaskError`` naming the file and key on any fault."""
    path = Path(path).expanduser().resolve()
    if not path.is_file():
        raise TaskError(path, None, "no such task file")
    try:
        spec = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise TaskError(path, None, f"not valid YAML: {exc}") from None
    if not isinstance(spec, dict):
        raise TaskError(path, None, "a task file is a YAML mapping (mjcf:, goal:, weights:, ...)")
    unknown = sorted(set(spec) - KEYS)
    if unknown:
        raise TaskError(path, unknown[0], f"unknown key; the keys are {', '.join(sorted(KEYS))}")
    model, mjcf = _compile(path, spec)
    return _system(path, spec, model, mjcf)


def _compile(path: Path, spec: dict) -> tuple[mujoco.MjModel, Path]:
    if "mjcf" not in spec:
        raise TaskError(path, "mjcf", "missing: the path of the robot's .xml or .urdf, relative to the task file")
    mjcf = _resolve_mjcf(path, spec["mjcf"])
    if not mjcf.is_file():
        raise TaskError(path, "mjcf", f"no such file {mjcf}")
    try:
        mspec = mujoco.MjSpec.from_file(str(mjcf))
    except Exception as exc:   # MuJoCo's parser says what is wrong and where
        raise TaskError(path, "mjcf", f"{mjcf.name} does not load: {exc}") from None
    urdf = mjcf.suffix.lower() == ".urdf"
    if urdf:
        _add_urdf_actuators(path, mspec, spec.get("actuators"))
    elif "actuators" in spec:
        raise TaskError(path, "actuators", "only for a URDF (an MJCF names its own actuators)")
    _add_frame_sensors(path, mspec, spec.get("sensors"))
    try:
        model = mspec.compile()
    except Exception as exc:
        raise TaskError(path, "mjcf", f"{mjcf.name} does not compile: {exc}") from None
    return model, mjcf


def _resolve_mjcf(path: Path, value) -> Path:
    """The robot file: relative to the task file, or ``package://PKG/rel/path`` inside an installed
    Python package (a robot that a package on PyPI ships)."""
    text = str(value)
    if not text.startswith("package://"):
        return (path.parent / text).resolve()
    pkg, _, rel = text[len("package://"):].partition("/")
    try:
        found = importlib.util.find_spec(pkg) if pkg else None
    except (ImportError, ValueError):
        found = None
    if found is None or not found.submodule_search_locations:
        raise TaskError(path, "mjcf", f"{text} is inside the Python package {pkg!r}, which is not installed "
                        f"(pip install {pkg}; the showcase robots: pip install 'quattro_ros[robots]')")
    return Path(next(iter(found.submodule_search_locations))) / rel


def _add_urdf_actuators(path, mspec, actuators) -> None:
    """URDF has no motors: ``actuators: {joint: {ctrlrange: [lo, hi], gear: g}}`` adds them."""
    if not isinstance(actuators, dict) or not actuators:
        raise TaskError(path, "actuators", "a URDF needs actuators: a map from joint name to "
                        "{ctrlrange: [lo, hi], gear: g} (URDF has no motors)")
    joints = {j.name for j in mspec.joints}
    for joint, opts in actuators.items():
        key = f"actuators.{joint}"
        if joint not in joints:
            raise TaskError(path, key, f"no joint {joint!r} in the URDF; its joints: {', '.join(sorted(joints))}")
        opts = opts or {}
        rng = opts.get("ctrlrange")
        if rng is None or len(rng) != 2 or not float(rng[0]) < float(rng[1]):
            raise TaskError(path, key + ".ctrlrange", f"needs [lo, hi] with lo < hi, got {rng!r}")
        gear = float(opts.get("gear", 1.0))
        mspec.add_actuator(name=str(joint), target=str(joint), trntype=mujoco.mjtTrn.mjTRN_JOINT,
                           gear=[gear, 0, 0, 0, 0, 0], ctrlrange=[float(rng[0]), float(rng[1])],
                           ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE)


def _add_frame_sensors(path, mspec, sensors) -> None:
    """``sensors: {name: {framepos: SITE_OR_BODY}}``: MuJoCo sensors the MJCF lacks, for residuals."""
    if sensors is None:
        return
    if not isinstance(sensors, dict):
        raise TaskError(path, "sensors", "a map from a new sensor's name to {framepos: SITE_OR_BODY}")
    sites, bodies = {s.name for s in mspec.sites}, {b.name for b in mspec.bodies}
    for name, opts in sensors.items():
        target = (opts or {}).get("framepos")
        if not isinstance(target, str):
            raise TaskError(path, f"sensors.{name}", "needs framepos: the name of a site or a body")
        if target in sites:
            objtype = mujoco.mjtObj.mjOBJ_SITE
        elif target in bodies:
            objtype = mujoco.mjtObj.mjOBJ_BODY
        else:
            raise TaskError(path, f"sensors.{name}.framepos", f"no site or body {target!r} in the model")
        mspec.add_sensor(name=str(name), type=mujoco.mjtSensor.mjSENS_FRAMEPOS, objtype=objtype, objname=target)


def _names(model, kind, count) -> list[str]:
    return [mujoco.mj_id2name(model, kind, i) or "" for i in range(count)]


def _actuator_names(model) -> tuple[str, ...]:
    """Each actuator's name, or ``<joint>_motor`` for an unnamed one on a joint (``actuator<i>`` else)."""
    out = []
    for i, name in enumerate(_names(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu)):
        if not name and model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT:
            name = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.actuator_trnid[i, 0]) or "") + "_motor"
        out.append(name if name and name != "_motor" else f"actuator{i}")
    return tuple(out)


def _dof_names(model, joints) -> list[str]:
    """One name per tangent DOF: the joint's, or ``<joint>_x .. _rz`` for free and ball joints."""
    names = [""] * model.nv
    for j, jn in enumerate(joints):
        va, kind = model.jnt_dofadr[j], model.jnt_type[j]
        jn = jn or f"joint{j}"
        if kind == mujoco.mjtJoint.mjJNT_FREE:
            parts = ("x", "y", "z", "rx", "ry", "rz")
        elif kind == mujoco.mjtJoint.mjJNT_BALL:
            parts = ("rx", "ry", "rz")
        else:
            parts = ("",)
        for k, p in enumerate(parts):
            names[va + k] = f"{jn}_{p}" if p else jn
    return names


def _vector(path, key, value, size, what) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TaskError(path, key, f"must be {size} numbers ({what}), got {value!r}") from None
    if arr.ndim != 1 or arr.size != size:
        raise TaskError(path, key, f"must be {size} numbers ({what}), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise TaskError(path, key, f"must be finite, got {value!r}")
    return arr


def _config(path, model, spec, key) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(qpos, qvel, ctrl or None) of ``goal`` or ``start``: ``keyframe: NAME`` or ``qpos: [...]``."""
    entry = spec.get(key)
    if entry is None:
        return model.qpos0.copy(), np.zeros(model.nv), None
    if not isinstance(entry, dict):
        raise TaskError(path, key, "needs {keyframe: NAME} or {qpos: [...], qvel: [...], ctrl: [...]}")
    bad = sorted(set(entry) - {"keyframe", "qpos", "qvel", "ctrl"})
    if bad:
        raise TaskError(path, f"{key}.{bad[0]}", "unknown key; use keyframe, qpos, qvel, ctrl")
    qpos, qvel, ctrl = model.qpos0.copy(), np.zeros(model.nv), None
    if "keyframe" in entry:
        kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, str(entry["keyframe"]))
        if kid < 0:
            keys = [k for k in _names(model, mujoco.mjtObj.mjOBJ_KEY, model.nkey) if k]
            raise TaskError(path, f"{key}.keyframe", f"no keyframe {entry['keyframe']!r} in the model; "
                            f"its keyframes: {', '.join(keys) or 'none'}")
        qpos, qvel = model.key_qpos[kid].copy(), model.key_qvel[kid].copy()
        ctrl = model.key_ctrl[kid].copy() if model.nu else None
    if "qpos" in entry:
        qpos = _vector(path, f"{key}.qpos", entry["qpos"], model.nq, "nq: the model's qpos")
    if "qvel" in entry:
        qvel = _vector(path, f"{key}.qvel", entry["qvel"], model.nv, "nv: the model's qvel")
    if "ctrl" in entry:
        ctrl = _vector(path, f"{key}.ctrl", entry["ctrl"], model.nu, "nu: one per actuator")
    return qpos, qvel, ctrl


def holding_control(model, qpos, qvel) -> np.ndarray:
    """The control that best holds ``(qpos, qvel)`` still: ``mj_inverse`` at zero acceleration, then the
    least-squares actuator forces that produce it, clipped to ``ctrlrange``."""
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    data.qacc[:] = 0.0
    mujoco.mj_inverse(model, data)
    need = data.qfrc_inverse.copy()
    # qfrc_actuator is affine in ctrl for the usual actuators: its columns from unit controls.
    M = np.empty((model.nv, model.nu))
    flags = model.opt.disableflags
    model.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL   # unit probes outside a ctrlrange too
    try:
        data.ctrl[:] = 0.0
        mujoco.mj_forward(model, data)
        base = data.qfrc_actuator.copy()
        for j in range(model.nu):
            data.ctrl[:] = 0.0
            data.ctrl[j] = 1.0
            mujoco.mj_forward(model, data)
            M[:, j] = data.qfrc_actuator - base
    finally:
        model.opt.disableflags = flags
    u = np.linalg.lstsq(M, need - base, rcond=None)[0] if model.nu else np.zeros(0)
    lo, hi = ctrl_range(model)
    return np.clip(u, lo, hi)


def ctrl_range(model) -> tuple[np.ndarray, np.ndarray]:
    limited = model.actuator_ctrllimited.astype(bool)
    return (np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf),
            np.where(limited, model.actuator_ctrlrange[:, 1], np.inf))


def _weights(path, spec_w, key, names, groups, default) -> np.ndarray:
    """Diagonal weights: a scalar, a list (one per entry), or a map from a group name to a scalar or a
    list over that group's entries (``groups``: name -> indices)."""
    size = len(names)
    value = spec_w.get(key, default)
    if isinstance(value, dict):
        w = np.zeros(size)
        for name, v in value.items():
            if name not in groups:
                raise TaskError(path, f"weights.{key}.{name}", f"no such name in the model; names: "
                                f"{', '.join(groups)}")
            idx = groups[name]
            w[idx] = _vector(path, f"weights.{key}.{name}", np.broadcast_to(v, (len(idx),)) if np.isscalar(v) else v,
                             len(idx), f"one per degree of freedom of {name}")
    elif np.isscalar(value):
        w = np.full(size, float(value))
    else:
        w = _vector(path, f"weights.{key}", value, size, "one per entry: " + ", ".join(names))
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise TaskError(path, f"weights.{key}", "weights must be finite and >= 0")
    return w


def _positive(path, spec, key, default, kind=float, prefix=""):
    value = spec.get(key, default)
    key = prefix + key
    try:
        ok = not isinstance(value, bool) and kind(value) == value and value > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise TaskError(path, key, f"must be a positive {'integer' if kind is int else 'number'}, got {value!r}")
    return kind(value)


def _system(path: Path, spec: dict, model: mujoco.MjModel, mjcf: Path) -> TaskSystem:
    if model.nu == 0:
        raise TaskError(path, "mjcf", f"{mjcf.name} has no actuators: nothing to control")
    if model.na:
        raise TaskError(path, "mjcf", f"{mjcf.name} has actuators with activation state (na={model.na}), "
                        "which a task's state (qpos, qvel) has no place for")
    integrator = INTEGRATOR_NAMES.get(int(model.opt.integrator))
    if integrator is None:
        raise TaskError(path, "mjcf", f"integrator {model.opt.integrator} is not one of {', '.join(INTEGRATOR_NAMES.values())}")
    integrator = spec.get("plan_integrator", integrator)
    if integrator not in INTEGRATOR_NAMES.values():
        raise TaskError(path, "plan_integrator", f"{integrator!r} is not one of {', '.join(INTEGRATOR_NAMES.values())}")
    actuators = _actuator_names(model)
    lo, hi = ctrl_range(model)
    unlimited = [a for a, lim in zip(actuators, model.actuator_ctrllimited) if not lim]
    if unlimited:
        raise TaskError(path, "mjcf", f"actuator(s) {', '.join(unlimited)} have no ctrlrange: the solver needs "
                        "input limits (give each a ctrlrange in the MJCF)")
    timestep = float(model.opt.timestep)
    plan_step = _positive(path, spec, "plan_step", timestep)
    sub = round(plan_step / timestep)
    if sub < 1 or abs(sub * timestep - plan_step) > 1e-9 * max(1.0, plan_step):
        raise TaskError(path, "plan_step", f"{plan_step} s is not a multiple of the MJCF's time step {timestep} s")
    dt = plan_step
    period = _positive(path, spec, "control_period", dt)
    every = round(period / dt)
    if every < 1 or abs(every * dt - period) > 1e-9 * max(1.0, period):
        step = f"the plan step {dt} s" if "plan_step" in spec else f"the MJCF's time step {dt} s"
        raise TaskError(path, "control_period", f"{period} s is not a multiple of {step}")
    horizon = _positive(path, spec, "horizon", 50, int)
    prompt_len = _positive(path, spec, "prompt_len", min(5, horizon - 1), int)
    if prompt_len >= horizon:
        raise TaskError(path, "prompt_len", f"must be below the horizon ({horizon}), got {prompt_len}")

    joints = _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt)
    dofs = _dof_names(model, joints)
    goal_q, goal_v, goal_u = _config(path, model, spec, "goal")
    start_q, start_v, _ = _config(path, model, spec, "start")
    smap = ChartMap(model, goal_q)
    x_goal = smap.from_mj(goal_q, goal_v, np.empty(2 * model.nv))
    start = smap.from_mj(start_q, start_v, np.empty(2 * model.nv))
    u_goal = holding_control(model, goal_q, goal_v) if goal_u is None else goal_u
    if np.any(u_goal < lo) or np.any(u_goal > hi):
        raise TaskError(path, "goal.ctrl", f"{u_goal.tolist()} is outside the actuators' ctrlrange")

    w = spec.get("weights") or {}
    if not isinstance(w, dict):
        raise TaskError(path, "weights", "a map with qpos, qvel, ctrl, terminal")
    bad = sorted(set(w) - {"qpos", "qvel", "ctrl", "terminal"})
    if bad:
        raise TaskError(path, f"weights.{bad[0]}", "unknown key; use qpos, qvel, ctrl, terminal")
    dof_groups = {}
    for j, jn in enumerate(joints):
        if jn:
            dof_groups[jn] = list(range(model.jnt_dofadr[j], model.jnt_dofadr[j] + _ndof(model, j)))
    act_groups = {a: [i] for i, a in enumerate(actuators)}
    wq = _weights(path, w, "qpos", dofs, dof_groups, 1.0)
    wv = _weights(path, w, "qvel", dofs, dof_groups, 0.1)
    wu = _weights(path, w, "ctrl", list(actuators), act_groups, 0.01)
    if not np.all(wu > 0):
        raise TaskError(path, "weights.ctrl", "every actuator needs a weight > 0 (the backward pass inverts it)")
    terminal = w.get("terminal", "lqr")
    if terminal == "lqr":
        scale = 10.0
    elif isinstance(terminal, (int, float)) and not isinstance(terminal, bool) and terminal > 0:
        scale = float(terminal)
    else:
        raise TaskError(path, "weights.terminal", f"lqr or a positive number (Qf = number x Q), got {terminal!r}")
    Q = np.diag(np.concatenate([wq, wv]))
    cost = QuadraticCost(Q=Q, R=np.diag(wu), Qf=scale * Q)

    residuals = _residuals(path, spec.get("residuals"), model)
    success = spec.get("success") or {}
    if not isinstance(success, dict):
        raise TaskError(path, "success", "a map: {state_error: TOL, residual: TOL, hold_s: S}")
    bad = sorted(set(success) - {"state_error", "residual", "hold_s"})
    if bad:
        raise TaskError(path, f"success.{bad[0]}", "unknown key; use state_error, residual, hold_s")
    # Judged by the state's distance to the goal, the residuals' norms, or both (whichever are given).
    tol = None if residuals and "state_error" not in success else \
        _positive(path, success, "state_error", 0.05, prefix="success.")
    residual_tol = _positive(path, success, "residual", 0.02, prefix="success.") if residuals else None
    if "residual" in success and not residuals:
        raise TaskError(path, "success.residual", "the task has no residuals")
    hold = _positive(path, success, "hold_s", 1.0, prefix="success.")
    blend = spec.get("blend") or {}
    eps = tuple(_positive(path, blend, key, default, prefix="blend.")
                for key, default in zip(("eps_low", "eps_high"), BLEND_THRESHOLDS))
    if not eps[0] < eps[1]:
        raise TaskError(path, "blend", f"eps_low must be below eps_high, got {eps}")
    site = spec.get("path_site")
    if site is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, str(site)) < 0 \
            and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, str(site)) < 0:
        raise TaskError(path, "path_site", f"no site or body {site!r} in the model")
    mpc = spec.get("mpc") or {}
    if not isinstance(mpc, dict) or not all(isinstance(k, str) for k in mpc):
        raise TaskError(path, "mpc", "a map from mpc_node parameter names to values (fd_scheme: forward, ...)")
    name = str(spec.get("name") or path.stem)
    fingerprint = _fingerprint(mjcf, spec, model, dt, x_goal, u_goal, cost, horizon, prompt_len, residuals)
    return TaskSystem(
        name=name, n=2 * model.nv, m=model.nu, dt=dt,
        state_names=tuple(dofs + [f"{d}_dot" for d in dofs]), input_names=actuators,
        u_min=lo, u_max=hi, cost=cost, x_goal=x_goal, u_goal=u_goal, params=np.zeros(0), start=start,
        control_period=every * dt, scenario_s=_positive(path, spec, "duration", 10.0),
        default_horizon=horizon, default_prompt_len=prompt_len, blend_thresholds=eps, integrator=integrator,
        task_path=str(path), mjcf=str(mjcf), origin=goal_q, joint_names=tuple(joints), actuator_names=actuators,
        residuals=residuals, success_tol=tol, residual_tol=residual_tol, success_hold_s=hold, path_site=None if site is None else str(site),
        fingerprint=fingerprint, mpc_params=dict(mpc), spec=spec, _model=model)


def _fingerprint(mjcf: Path, spec: dict, model, plan_step, x_goal, u_goal, cost, horizon, prompt_len,
                 residuals) -> str:
    """sha256 of what decides a trained model's gains: the robot file's bytes, the motors and sensors the
    task adds, and the problem as resolved (sizes, time and plan steps, goal and its control, weights, horizon,
    prompt, residuals). Not the start, success rule, duration or mpc: settings, which leave the gains as
    they are; numbers rounded to 1e-9, so that MuJoCo's rounding across releases does not count."""
    def numbers(a):
        return np.round(np.asarray(a, dtype=float), 9).tolist()
    problem = {"robot_file": hashlib.sha256(mjcf.read_bytes()).hexdigest(),
               "actuators": spec.get("actuators"), "sensors": spec.get("sensors"),
               "sizes": [int(model.nq), int(model.nv), int(model.nu)], "timestep": float(model.opt.timestep), "plan_step": float(plan_step),
               "integrator": int(model.opt.integrator), "x_goal": numbers(x_goal), "u_goal": numbers(u_goal),
               "Q": numbers(np.diag(cost.Q)), "R": numbers(np.diag(cost.R)), "Qf": numbers(np.diag(cost.Qf)),
               "horizon": horizon, "prompt_len": prompt_len,
               "residuals": [[r.sensor, r.weight, numbers(r.target)] for r in residuals]}
    if "plan_integrator" in spec:          # only when given: the fingerprints of tasks without it stay as they were
        problem["plan_integrator"] = spec["plan_integrator"]
    return hashlib.sha256(json.dumps(problem, sort_keys=True, default=str).encode()).hexdigest()


def _ndof(model, j) -> int:
    kind = model.jnt_type[j]
    return 6 if kind == mujoco.mjtJoint.mjJNT_FREE else 3 if kind == mujoco.mjtJoint.mjJNT_BALL else 1


def _residuals(path, entries, model) -> tuple[Residual, ...]:
    if entries is None:
        return ()
    if not isinstance(entries, list):
        raise TaskError(path, "residuals", "a list of {sensor: NAME, weight: W, target: [...]}")
    out = []
    for i, e in enumerate(entries):
        key = f"residuals[{i}]"
        if not isinstance(e, dict) or "sensor" not in e:
            raise TaskError(path, key, "needs sensor: NAME (and weight, target)")
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, str(e["sensor"]))
        if sid < 0:
            names = [s for s in _names(model, mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor) if s]
            raise TaskError(path, f"{key}.sensor", f"no sensor {e['sensor']!r} in the model; its sensors: "
                            f"{', '.join(names) or 'none'} (a task's sensors: key adds framepos sensors)")
        adr, dim = int(model.sensor_adr[sid]), int(model.sensor_dim[sid])
        target = _vector(path, f"{key}.target", e.get("target", [0.0] * dim), dim,
                         f"the sensor's dimension, {dim}")
        weight = _positive(path, e, "weight", 1.0, prefix=key + ".")
        out.append(Residual(str(e["sensor"]), weight, target, (adr, adr + dim)))
    return tuple(out)
