"""A task robot's arm in Crocoddyl, built from the task's own MJCF, with Crocoddyl's own models only
(no Python inside its loop): BoxFDDP on the reach of ``robots/pusher_reach.yaml``.

Model: ``pin.buildModelFromMJCF`` of the task's MJCF (kinematic tree, joint axes, armature),
restricted to the actuated joints (``pin.buildReducedModel``; pin 3.8's parser already leaves out
the pusher's puck and goal marker, whose slide joints no motor drives). Its inertias are replaced
by MuJoCo's compiled ones (mass, centre and inertia of every body, summed per joint): pin 3.8 leaves
all of the pusher's bodies but the wrist roll link massless (``inertiafromgeom`` is not applied to
them). What Pinocchio's forward dynamics lack: MuJoCo's joint damping (the pusher's 1.0 / 0.1
N m s/rad, which MuJoCo's Euler integrates implicitly), its joint limits (constraints in MuJoCo's
dynamics; here a barrier cost, below) and contacts (the arm's capsules against the table and the
puck; the reach stays clear of both). With MuJoCo's damping set to zero the two rollouts agree
within the limits (``test/peers``); with it, the peer plans for a lighter-damped arm than the plant,
which the cost match measures.

Problem (nodes: ``CrocoddylArmMPC``), as our iLQR's with the task's settings:
- ``DifferentialActionModelFreeFwdDynamics`` with ``ActuationModelFull`` (motors: torque =
  gear x ctrl; Crocoddyl's control is the torque, so its bounds are gear x ctrlrange and its
  weights R / gear^2), one ``IntegratedActionModelEuler`` step of the plan step per node (MuJoCo's
  semi-implicit Euler: v' = v + a dt, q' = q + v' dt);
- running cost per node, weights divided by dt (the Euler model integrates dt x l): the task's qpos /
  qvel weights on ``ResidualModelState``, its ctrl weights on ``ResidualModelControl``, the
  fingertip residual's weight on ``ResidualModelFrameTranslation`` of a frame at the point MuJoCo's
  ``framepos`` sensor reads (a body's inertial frame, xipos); and the joint limits as
  ``ActivationModelQuadraticBarrier`` on the positions (``LIMIT_WEIGHT``, zero within the range: a
  plan that passes a limit in Pinocchio's model is stopped there by MuJoCo's);
- terminal cost: our LQR cost-to-go 1/2 dx^T P dx (P of the DARE, a full matrix, the arm's block)
  plus the fingertip residual. No Crocoddyl residual weighs a state by a full matrix, so P sits on
  one extra node, an ``ActionModelLQR`` that copies the state (A = I, B = 0) and costs
  1/2 x^T P x - x_goal^T P x (its unit control weight is moot: B = 0, the control stays 0); the
  terminal node after it holds the fingertip and limit terms. Within the limits Crocoddyl's objective
  is then ours less the constant 1/2 x_goal^T P x_goal, added back to the reported cost.

The reference must be constant (the task's goal); the puck and goal-marker coordinates of our state
are left as they are (our plan does not move them either; their constant cost: ``outside_cost``).
"""
from __future__ import annotations

import crocoddyl
import mujoco
import numpy as np
import pinocchio as pin

from ..control import ilqr
from .problem import OCP, PeerController, shift_stages

LIMIT_WEIGHT = 1e4     # of the joint-limit barrier: 1/2 w d^2 for a position d rad outside its range


def _actuated_joints(mj) -> list[int]:
    """MuJoCo joint ids of the actuators, in actuator order; raises unless each actuator is a motor
    (force = gear x ctrl) on its own hinge or slide joint."""
    ids = []
    for i in range(mj.nu):
        j = int(mj.actuator_trnid[i, 0])
        if int(mj.actuator_trntype[i]) != int(mujoco.mjtTrn.mjTRN_JOINT) or int(mj.jnt_type[j]) not in (
                int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)) or mj.actuator_gainprm[i, 0] != 1 \
                or np.any(mj.actuator_biasprm[i, :3]) or j in ids:
            raise ValueError(f"actuator {i} is not a motor on its own hinge or slide joint")
        ids.append(j)
    return ids


def arm_model(system):
    """(pin.Model of the actuated joints with MuJoCo's inertias and armature, MuJoCo joint ids in its
    joint order, gears in that order)."""
    mj = system.compile()
    joints = _actuated_joints(mj)
    names = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
    full = pin.buildModelFromMJCF(system.mjcf)
    lock = [full.getJointId(n) for n in list(full.names)[1:] if n not in names]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    order = [names.index(n) for n in list(model.names)[1:]]
    if order != list(range(len(names))):
        raise ValueError(f"the actuators drive {names}, Pinocchio's joints are {list(model.names)[1:]}: "
                         "other orders are not mapped")
    # MuJoCo's compiled inertias, each body's summed into the joint that moves it (at qpos0).
    d = mujoco.MjData(mj)
    mujoco.mj_kinematics(mj, d)
    q0 = mj.qpos0[mj.jnt_qposadr[joints]]
    pdata = model.createData()
    pin.forwardKinematics(model, pdata, q0)
    inertias = [pin.Inertia.Zero() for _ in range(model.njoints)]
    for b in range(1, mj.nbody):
        a = b
        while a > 0 and not any(mj.jnt_bodyid[j] == a for j in joints):
            a = int(mj.body_parentid[a])
        if a == 0:
            continue        # fixed to the world, or moved by no actuated joint
        j = next(j for j in joints if mj.jnt_bodyid[j] == a)
        world = pin.SE3(d.ximat[b].reshape(3, 3), d.xipos[b].copy()).act(
            pin.Inertia(float(mj.body_mass[b]), np.zeros(3), np.diag(mj.body_inertia[b])))
        k = model.getJointId(names[joints.index(j)])
        inertias[k] = inertias[k] + pdata.oMi[k].actInv(world)
    for k in range(1, model.njoints):
        model.inertias[k] = inertias[k]
    model.armature = mj.dof_armature[mj.jnt_dofadr[joints]].copy()
    model.gravity.linear = mj.opt.gravity.copy()
    return model, joints, mj.actuator_gear[:, 0].copy()


def point_frame(model, mj, body: str) -> int:
    """Add (once) a frame at the point MuJoCo's framepos of ``body`` reads (its inertial frame's origin)."""
    name = f"{body}_framepos"
    if model.existFrame(name):
        return model.getFrameId(name)
    parent = model.frames[model.getFrameId(body)]
    at = parent.placement * pin.SE3(np.eye(3), mj.body_ipos[mj.body(body).id].copy())
    return model.addFrame(pin.Frame(name, parent.parentJoint, at, pin.FrameType.OP_FRAME))


class ArmCoordinates:
    """Our chart state [dq (nv), qvel (nv)] of the whole MJCF <-> Crocoddyl's [q, v] of the arm."""

    def __init__(self, system, joints):
        mj = system.compile()
        self.dofs = mj.jnt_dofadr[joints].astype(int)
        self.q0 = system.origin[mj.jnt_qposadr[joints]].copy()
        self.nv = mj.nv

    def to_croc(self, s):
        s = np.asarray(s, dtype=np.float64)
        return np.concatenate([self.q0 + s[self.dofs], s[self.nv + self.dofs]])

    def to_ours(self, x, like):
        out = np.array(like, dtype=np.float64)
        k = self.dofs.size
        out[self.dofs], out[self.nv + self.dofs] = x[:k] - self.q0, x[k:]
        return out


def _point_source(system, mj, sensor: str) -> str:
    """The body whose xipos a residual's framepos sensor reads."""
    sid = mj.sensor(sensor).id
    if int(mj.sensor_type[sid]) != int(mujoco.mjtSensor.mjSENS_FRAMEPOS) \
            or int(mj.sensor_objtype[sid]) != int(mujoco.mjtObj.mjOBJ_BODY) \
            or mj.sensor_refid[sid] >= 0:
        raise ValueError(f"residual {sensor}: only world-frame framepos sensors of a body are mapped")
    return mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_BODY, int(mj.sensor_objid[sid]))


class CrocoddylArmMPC(PeerController):
    """BoxFDDP per control period on a task robot's arm, warm-started from the previous (xs, us) shifted.

    Nodes: T running Euler models, one ``ActionModelLQR`` carrying the terminal P (state copied),
    and the terminal model with the fingertip residuals (see the module's docstring).
    """

    name = "crocoddyl"

    def __init__(self, ocp: OCP, max_iterations: int = 10, th_stop: float = 1e-5):
        super().__init__(ocp)
        s, T, c = ocp.system, ocp.horizon, ocp.cost
        mj = s.compile()
        model, joints, gear = arm_model(s)
        self.coords = ArmCoordinates(s, joints)
        self.gear = gear
        frames = [(point_frame(model, mj, _point_source(s, mj, r.sensor)), r) for r in s.residuals]
        self.state = crocoddyl.StateMultibody(model)
        actuation = crocoddyl.ActuationModelFull(self.state)
        nu = actuation.nu
        k = self.coords.dofs
        idx = np.concatenate([k, self.coords.nv + k])
        x_goal = self.coords.to_croc(s.x_goal)
        wx = np.diag(c.Q)[idx]
        wu = np.diag(c.R) / gear ** 2
        lb, ub = gear * s.u_min, gear * s.u_max

        # MuJoCo's joint limits are constraints of its dynamics; Pinocchio's have none, so they become a
        # quadratic barrier on the positions, zero within the range (the costs agree on any plan inside it).
        limited = mj.jnt_limited[joints].astype(bool)
        bounds = crocoddyl.ActivationBounds(
            np.concatenate([np.where(limited, mj.jnt_range[joints, 0], -np.inf), np.full(k.size, -np.inf)]),
            np.concatenate([np.where(limited, mj.jnt_range[joints, 1], np.inf), np.full(k.size, np.inf)]))

        def terms(costs, scale):
            costs.addCost("limits", crocoddyl.CostModelResidual(
                self.state, crocoddyl.ActivationModelQuadraticBarrier(bounds),
                crocoddyl.ResidualModelState(self.state, np.zeros(self.state.nx), nu)), LIMIT_WEIGHT * scale)
            for fid, r in frames:
                costs.addCost(f"tip {r.sensor}", crocoddyl.CostModelResidual(
                    self.state, crocoddyl.ActivationModelWeightedQuad(np.full(3, r.weight * scale)),
                    crocoddyl.ResidualModelFrameTranslation(self.state, fid, r.target, nu)), 1.0)

        running = []
        for _ in range(T):
            costs = crocoddyl.CostModelSum(self.state, nu)
            costs.addCost("x", crocoddyl.CostModelResidual(
                self.state, crocoddyl.ActivationModelWeightedQuad(wx / s.dt),
                crocoddyl.ResidualModelState(self.state, x_goal, nu)), 1.0)
            costs.addCost("u", crocoddyl.CostModelResidual(
                self.state, crocoddyl.ActivationModelWeightedQuad(wu / s.dt),
                crocoddyl.ResidualModelControl(self.state, gear * s.u_goal)), 1.0)
            terms(costs, 1.0 / s.dt)
            dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(self.state, actuation, costs)
            iam = crocoddyl.IntegratedActionModelEuler(dam, s.dt)
            iam.u_lb, iam.u_ub = lb, ub
            running.append(iam)
        P = c.Qf[np.ix_(idx, idx)]
        P = 0.5 * (P + P.T)
        n = idx.size
        lqr = crocoddyl.ActionModelLQR(np.eye(n), np.zeros((n, nu)), P, np.eye(nu), np.zeros((n, nu)),
                                       np.zeros(n), -P @ x_goal, np.zeros(nu))
        running.append(lqr)
        self.constant = 0.5 * float(x_goal @ P @ x_goal)
        costs = crocoddyl.CostModelSum(self.state, nu)
        terms(costs, 1.0)
        terminal = crocoddyl.IntegratedActionModelEuler(
            crocoddyl.DifferentialActionModelFreeFwdDynamics(self.state, actuation, costs), 0.0)
        self.problem = crocoddyl.ShootingProblem(x_goal, running, terminal)
        self.solver = crocoddyl.SolverBoxFDDP(self.problem)
        self.solver.th_stop = th_stop
        self.max_iterations = max_iterations
        self._xs = self._us = None

    def reset(self) -> None:
        super().reset()
        self._xs = self._us = None

    def rollout(self, x0, U) -> np.ndarray:
        """Crocoddyl's states [T+1, n] (ours, puck as in x0) of our inputs U [T, m] from our x0."""
        self.problem.x0 = self.coords.to_croc(x0)
        us = [self.gear * u for u in U] + [np.zeros(self.gear.size)]
        xs = self.problem.rollout(us)
        return np.array([self.coords.to_ours(x, x0) for x in list(xs)[:-1]])

    def own_cost(self, x0, U) -> float:
        """Crocoddyl's objective (plus the constant) of our inputs U from x0, on its own rollout."""
        self.problem.x0 = self.coords.to_croc(x0)
        us = [self.gear * u for u in U] + [np.zeros(self.gear.size)]
        return float(self.problem.calc(self.problem.rollout(us), us)) + self.constant

    def outside_cost(self, x0) -> float:
        """Our cost of the coordinates outside the arm (the puck's, the goal marker's) held at x0's values over
        the horizon: a constant of every plan, in our objective and not in Crocoddyl's."""
        X = np.tile(x0, (self.ocp.horizon + 1, 1))
        X[:, self.coords.dofs] = 0.0
        X[:, self.coords.nv + self.coords.dofs] = 0.0
        problem = self.ocp.problem(self.ocp.Xref(0.0))
        problem.extra = None
        return float(ilqr.evaluate(problem, X, self.ocp.Uref))

    def _solve(self, x0, Xref, shift):
        if np.ptp(Xref, axis=0).max() > 0 or np.abs(Xref[0] - self.ocp.system.x_goal).max() > 0:
            raise ValueError("crocoddyl_arm follows the task's constant goal only")
        xc0 = self.coords.to_croc(x0)
        self.problem.x0 = xc0
        if shift is None or self._xs is None:
            us = [self.gear * u for u in self.ocp.Uref] + [np.zeros(self.gear.size)]
            xs = list(self.problem.rollout(us))
        else:
            # the LQR node copies the state and keeps its zero control: shift the T + 1 states before it
            xs = list(shift_stages(np.array(self._xs[:-1]), shift))
            xs.append(xs[-1])
            us = list(shift_stages(np.array(self._us[:-1]), shift)) + [self._us[-1]]
        xs[0] = xc0
        self.solver.solve(xs, us, self.max_iterations, False)
        self._xs, self._us = [np.array(x) for x in self.solver.xs], [np.array(u) for u in self.solver.us]
        U = np.array(self._us[:-1]) / self.gear
        converged = self.solver.stop <= self.solver.th_stop
        return U, self.solver.cost + self.constant, self.solver.iter, converged, {}
