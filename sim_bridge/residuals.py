"""``SensorResiduals``: a task's residuals on its MJCF's sensors, as further state costs of iLQR.

    cost(X) = sum_t sum_i 1/2 w_i |s_i(x_t) - target_i|^2,   t = 0..T,

with ``s_i`` MuJoCo's own sensor ``i`` (``sensordata`` rows of ``Residual.rows``). The solver
sees it through ``quattro_ros.control.ilqr.StateCost``: ``value`` for every trial of the
line search, ``expand`` (Gauss-Newton: gradient ``C^T W r``, Hessian ``C^T W C``) once per
nominal trajectory. Sensors and their Jacobians ``C = ds/dx`` come from one batched
``mujoco.rollout`` call of one step each (C, no Python per state): MuJoCo computes
``sensordata`` in the forward pass at the start of a step, so a one-step rollout's sensor
rows are the sensors of its initial state. ``C`` is by forward differences in the chart
coordinates themselves (``sim_bridge.chart``), so no chain rule is needed; only the position
half of the state is perturbed when every residual's sensor is a position-stage sensor.
When every residual is a world-frame ``framepos`` of a site, body or geom (an end effector), ``C``
comes instead from MuJoCo's point Jacobian (``mj_jac``) after one kinematics pass per state:
exact, and on the pusher arm (nv = 11, 26 states) about 1 ms against 8 ms for the differences.

``targets`` move at run time (``set_target``): the graph's ``reference`` topic and moving
targets in ``quattro sim`` set them.
"""
from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from quattro_ros.control.metrics import evaluate_run
from quattro_ros.systems.base import InputError, check_vector

from .task import TaskSystem

_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


class SensorResiduals:
    """The residuals of ``system`` (a ``TaskSystem``); ``eps``: the finite-difference step."""

    def __init__(self, system: TaskSystem, eps: float = 1e-6):
        self.system = system
        self.model = system.compile()
        self.map = system.state_map(self.model)
        self.residuals = system.residuals
        self.names = tuple(r.sensor for r in self.residuals)
        self.targets = {r.sensor: r.target.copy() for r in self.residuals}
        self.eps = float(eps)
        rows = [np.arange(*r.rows) for r in self.residuals]
        self._rows = np.concatenate(rows) if rows else np.zeros(0, dtype=int)
        self._w = np.concatenate([np.full(r.rows[1] - r.rows[0], r.weight) for r in self.residuals]) \
            if rows else np.zeros(0)
        pos_stage = int(mujoco.mjtStage.mjSTAGE_POS)
        sids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SENSOR, nm) for nm in self.names]
        self._perturb = self.map.nv if all(self.model.sensor_needstage[i] == pos_stage for i in sids) \
            else self.map.n
        self._frames = self._framepos_frames(sids)
        self._kin = mujoco.MjData(self.model)
        self._nstate = mujoco.mj_stateSize(self.model, _STATE_SPEC)
        self._data = [mujoco.MjData(self.model)]
        self._roller = mj_rollout.Rollout(nthread=0)

    def set_target(self, name: str, value) -> None:
        """Move residual ``name``'s target (raises ``InputError`` for an unknown name or a wrong size)."""
        if name not in self.targets:
            raise InputError(f"no residual on sensor {name!r}; residuals: {', '.join(self.names) or 'none'}")
        self.targets[name] = check_vector(f"target of residual {name}", value, self.targets[name].size)

    def set_targets(self, values) -> None:
        """Move every residual's target at once: ``values`` concatenated in the task's order."""
        values = check_vector("residual targets", values, self.target_vector().size)
        at = 0
        for name in self.names:
            k = self.targets[name].size
            self.targets[name] = values[at:at + k].copy()
            at += k

    def target_vector(self) -> np.ndarray:
        return np.concatenate([self.targets[n] for n in self.names]) if self.names else np.zeros(0)

    def sensors(self, X: np.ndarray) -> np.ndarray:
        """The residuals' sensor rows ``[N, k]`` at the states ``X [N, n]``."""
        X = np.asarray(X, dtype=np.float64)
        N = X.shape[0]
        qpos, qvel = self.map.to_mj_batch(X)
        state = np.zeros((N, self._nstate))
        nq, nv = self.map.nq, self.map.nv
        state[:, 1:1 + nq], state[:, 1 + nq:1 + nq + nv] = qpos, qvel
        sensordata = np.empty((N, 1, self.model.nsensordata))
        self._roller.rollout([self.model] * N, self._data, state, np.zeros((N, 1, self.model.nu)),
                             control_spec=mujoco.mjtState.mjSTATE_CTRL.value, skip_checks=True, nstep=1,
                             state=np.empty((N, 1, self._nstate)), sensordata=sensordata)
        return sensordata[:, 0, self._rows]

    def errors(self, X: np.ndarray) -> np.ndarray:
        """``s(x) - target`` per state ``[N, k]``."""
        return self.sensors(X) - self.target_vector()

    def value(self, X: np.ndarray) -> float:
        r = self.errors(X)
        return float(0.5 * np.sum(self._w * r * r))

    def expand(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r, C = self._framepos_jacobians(X) if self._frames is not None else self._fd_jacobians(X)
        WC = self._w[None, :, None] * C
        return np.einsum("tki,tk->ti", WC, r), np.einsum("tki,tkj->tij", C, WC)

    def _fd_jacobians(self, X):
        """(residuals [N, k], C [N, k, n]) by forward differences, all states and nudges in one rollout."""
        N, n = X.shape
        p, eps = self._perturb, self.eps
        batch = np.repeat(X[:, None, :], 1 + p, axis=1)        # [N, 1 + p, n]: nominal, then nudges
        batch[:, 1 + np.arange(p), np.arange(p)] += eps
        s = self.sensors(batch.reshape(N * (1 + p), n)).reshape(N, 1 + p, -1)
        C = np.zeros((N, s.shape[2], n))
        C[:, :, :p] = (s[:, 1:] - s[:, :1]).transpose(0, 2, 1) / eps
        return s[:, 0] - self.target_vector(), C

    def _framepos_jacobians(self, X):
        """(residuals, C) of world-frame ``framepos`` sensors from MuJoCo's own point Jacobians
        (``mj_jac`` at the site or body): exact, and one kinematics pass per state instead of nv + 1
        simulated steps."""
        N, n = X.shape
        nv, d, model = self.map.nv, self._kin, self.model
        qpos, _ = self.map.to_mj_batch(X)
        r = np.empty((N, self._rows.size))
        C = np.zeros((N, self._rows.size, n))
        jacp = np.empty((3, nv))
        for t in range(N):
            d.qpos[:] = qpos[t]
            mujoco.mj_kinematics(model, d)
            mujoco.mj_comPos(model, d)
            for k, (body, point) in enumerate(self._frames(d)):
                row = 3 * k
                mujoco.mj_jac(model, d, jacp, None, point, body)
                r[t, row:row + 3] = point
                C[t, row:row + 3, :nv] = jacp
        T = self.map.state_jacobian(X)
        if T is not None:                   # d tangent / d chart, for free and ball joints
            C = C @ T
        return r - self.target_vector(), C

    def _framepos_frames(self, sids):
        """For residuals that are all world-frame framepos sensors of sites, bodies or geoms: a function giving,
        for MjData after kinematics, each sensor's (body id, world point); else None."""
        m = self.model
        # MuJoCo's framepos of a "body" is its inertial frame (xipos), of an "xbody" its body frame (xpos).
        points = {int(mujoco.mjtObj.mjOBJ_SITE): ("site_xpos", m.site_bodyid),
                  int(mujoco.mjtObj.mjOBJ_BODY): ("xipos", None), int(mujoco.mjtObj.mjOBJ_XBODY): ("xpos", None),
                  int(mujoco.mjtObj.mjOBJ_GEOM): ("geom_xpos", m.geom_bodyid)}
        spec = []
        for i in sids:
            kind = int(m.sensor_objtype[i])
            if int(m.sensor_type[i]) != int(mujoco.mjtSensor.mjSENS_FRAMEPOS) or m.sensor_refid[i] >= 0 \
                    or kind not in points:
                return None
            field_name, bodies = points[kind]
            o = int(m.sensor_objid[i])
            spec.append((field_name, o, o if bodies is None else int(bodies[o])))

        def frames(d):
            return [(body, getattr(d, field_name)[o]) for field_name, o, body in spec]
        return frames

    def norms(self, x: np.ndarray) -> dict:
        """Each residual's error norm at one state ``x``, by sensor name."""
        r = self.errors(np.asarray(x, dtype=np.float64)[None])[0]
        out, at = {}, 0
        for res in self.residuals:
            k = res.rows[1] - res.rows[0]
            out[res.sensor] = float(np.linalg.norm(r[at:at + k]))
            at += k
        return out


def task_metrics(system: TaskSystem, t, X, Xref, targets=None) -> dict:
    """How a task robot's run did: ``final_state_error`` (the tangent-space distance to ``Xref``),
    each residual's final norm by sensor name (``residual_norms``), and ``success`` by the task's
    rule: the state within ``success_tol`` and / or every residual within ``residual_tol``, over the
    last ``success_hold_s`` seconds. ``targets [N, k]``: the residual targets at each sample, when
    they moved (else the task's own)."""
    t, X = np.asarray(t), np.asarray(X)
    if system.success_tol is not None:
        out = evaluate_run(system, t, X, Xref)
    else:
        out = {"final_state_error": float(np.linalg.norm(X[-1] - Xref[-1])), "success": True}
    if system.residuals:
        res = SensorResiduals(system)
        err = res.sensors(X) - (res.target_vector() if targets is None else np.asarray(targets))
        at, norms = 0, {}
        for r in res.residuals:
            k = r.rows[1] - r.rows[0]
            norms[r.sensor] = np.linalg.norm(err[:, at:at + k], axis=1)
            at += k
        held = t >= t[-1] - system.success_hold_s
        out["residual_norms"] = {name: float(v[-1]) for name, v in norms.items()}
        out["success"] = bool(out["success"] and all(np.all(v[held] < system.residual_tol) for v in norms.values()))
    return out
