"""The MPC problem in Crocoddyl: BoxFDDP on Pinocchio models built in code.

Models (from our own descriptions, so the peer's robot is ours):
- cart-pole: a prismatic joint along x carrying the cart, a revolute joint about y carrying
  the pole (a uniform rod: mass and half-length from ``system.params``, inertia m l^2 / 3
  about its centre); ``CartActuation`` drives the cart only (a small Python actuation model:
  boxing a pole torque to [0, 0] instead stalls BoxFDDP's line search);
- quadrotor: a free-flyer with the MJCF's mass and diagonal inertia
  (``systems.quadrotor.read_mjcf``) and four ``Thruster``s at the rotor sites with the
  MJCF's yaw-torque coefficients (``ActuationModelFloatingBaseThrusters``).

Dynamics: Pinocchio's forward dynamics with its analytic derivatives, one RK4 step of dt
per node (``IntegratedActionModelRK``, the same discretization as ours; the quadrotor's
RK4 runs on the Lie group, ours on Euler angles, a difference of higher order in dt).

Cost: ours, as closely as Crocoddyl's own residuals allow. Its RK4 integrates the running
cost over the four stages (dt (l1 + 2 l2 + 2 l3 + l4) / 6) where ours sums l at the knots:
the running weights are divided by dt, and the small remaining difference is why the cost
match compares our cost of the peer's inputs. Running state costs are Crocoddyl's own
residuals: the cart-pole's state residual (exactly ours, reordered); the quadrotor's world
position and world-frame velocities (exactly ours) and its rotation vector log(R) in place of
our Euler angles (equal to first order). The terminal cost (the full LQR matrix, in our
coordinates) is ``OurStateResidual``, a Python residual with its analytic Jacobian.
"""
from __future__ import annotations

import time

import crocoddyl
import numpy as np
import pinocchio as pin

from ..systems.quadrotor import GRAVITY, read_mjcf
from .problem import OCP, PeerController, shift_stages


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class CartpoleCoordinates:
    """Crocoddyl's [x, theta, xdot, thetadot] <-> our [x, xdot, theta, thetadot]."""

    ORDER = np.array([0, 2, 1, 3])  # ours[i] = croc[ORDER[i]]

    def to_croc(self, s):
        return np.asarray(s, dtype=np.float64)[np.argsort(self.ORDER)]

    def to_ours(self, x):
        return np.asarray(x)[self.ORDER]

    def jacobian(self, x):
        """d ours / d (Crocoddyl's tangent) [4, 4]: a permutation."""
        return np.eye(4)[self.ORDER]


class QuadrotorCoordinates:
    """Crocoddyl's free-flyer [p, quat (x, y, z, w), v_body, w_body] <-> our
    [p, v_world, roll, pitch, yaw (R = Rz Ry Rx), w_body]."""

    def to_croc(self, s):
        R = pin.rpy.rpyToMatrix(*s[6:9])
        q = pin.Quaternion(R).coeffs()
        return np.concatenate([s[:3], q, R.T @ s[3:6], s[9:12]])

    def to_ours(self, x):
        R = pin.Quaternion(x[6], x[3], x[4], x[5]).toRotationMatrix()
        return np.concatenate([x[:3], R @ x[7:10], pin.rpy.matrixToRpy(R), x[10:13]])

    def jacobian(self, x):
        """d ours / d tangent [12, 12]; the tangent is (dp_body, dtheta_body, dv_body, dw_body):
        Pinocchio integrates a free flyer as M exp(dq), so dp = R dp_body and R' = R exp(dtheta)."""
        R = pin.Quaternion(x[6], x[3], x[4], x[5]).toRotationMatrix()
        phi, th, _ = pin.rpy.matrixToRpy(R)
        J = np.zeros((12, 12))
        J[0:3, 0:3] = R
        J[3:6, 3:6] = -R @ _skew(x[7:10])
        J[3:6, 6:9] = R
        # Euler rates from body rates, as in systems.quadrotor.
        J[6:9, 3:6] = [[1.0, np.sin(phi) * np.tan(th), np.cos(phi) * np.tan(th)],
                       [0.0, np.cos(phi), -np.sin(phi)],
                       [0.0, np.sin(phi) / np.cos(th), np.cos(phi) / np.cos(th)]]
        J[9:12, 9:12] = np.eye(3)
        return J


class OurStateResidual(crocoddyl.ResidualModelAbstract):
    """r = W (s(x) - s_ref) with s(x) our state of Crocoddyl's x; ``seconds`` adds up its time."""

    seconds = 0.0

    def __init__(self, state, nu, coords, W, s_ref):
        crocoddyl.ResidualModelAbstract.__init__(self, state, W.shape[0], nu, True, True, False)
        self.coords, self.W, self.s_ref = coords, W, np.array(s_ref, dtype=np.float64)

    def calc(self, data, x, u=None):
        t0 = time.perf_counter()
        data.r[:] = self.W @ (self.coords.to_ours(x) - self.s_ref)
        OurStateResidual.seconds += time.perf_counter() - t0

    def calcDiff(self, data, x, u=None):
        t0 = time.perf_counter()
        data.Rx[:, :] = self.W @ self.coords.jacobian(x)
        OurStateResidual.seconds += time.perf_counter() - t0


class CartActuation(crocoddyl.ActuationModelAbstract):
    """tau = [u, 0]: only the cart is actuated (a zero-width box on a pole torque stalls BoxFDDP)."""

    def __init__(self, state):
        crocoddyl.ActuationModelAbstract.__init__(self, state, 1)

    def calc(self, data, x, u):
        data.tau[:] = [u[0], 0.0]

    def calcDiff(self, data, x, u):
        data.dtau_du[0] = 1.0  # a [2, 1] matrix, seen from Python as a vector

    def commands(self, data, x, tau):
        data.u[:] = tau[:1]

    def torqueTransform(self, data, x, u):
        data.Mtau[0] = 1.0


def cartpole_model(system):
    mc, mp, l, _ = (float(v) for v in system.params[:4])
    model = pin.Model()
    cart = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "cart_slider")
    model.appendBodyToJoint(cart, pin.Inertia(mc, np.zeros(3), 1e-3 * np.eye(3)), pin.SE3.Identity())
    pole = model.addJoint(cart, pin.JointModelRY(), pin.SE3.Identity(), "pole_hinge")
    rod = mp * l * l / 3.0
    model.appendBodyToJoint(pole, pin.Inertia(mp, np.array([0.0, 0.0, l]), np.diag([rod, rod, 1e-9])),
                            pin.SE3.Identity())
    model.gravity.linear = np.array([0.0, 0.0, -float(system.params[3])])
    state = crocoddyl.StateMultibody(model)
    return state, CartActuation(state), CartpoleCoordinates(), system.u_min.copy(), system.u_max.copy()


def quadrotor_model(system):
    body = read_mjcf()
    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(root, pin.Inertia(body["mass"], np.zeros(3), np.diag(body["inertia"])),
                            pin.SE3.Identity())
    model.addJointFrame(root)
    model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    state = crocoddyl.StateMultibody(model)
    # A clockwise thruster's reaction torque is +c about body z in Crocoddyl; the MJCF's sign picks the type.
    thrusters = [crocoddyl.Thruster(pin.SE3(np.eye(3), np.array([xy[0], xy[1], 0.0])), abs(c),
                                    crocoddyl.ThrusterType.CW if c > 0 else crocoddyl.ThrusterType.CCW, lo, hi)
                 for xy, c, lo, hi in zip(body["rotor_xy"], body["yaw_coeff"], body["u_min"], body["u_max"])]
    actuation = crocoddyl.ActuationModelFloatingBaseThrusters(state, thrusters)
    return state, actuation, QuadrotorCoordinates(), np.array(body["u_min"]), np.array(body["u_max"])


MODELS = {"cartpole": cartpole_model, "quadrotor": quadrotor_model}


def self_check(tol: float = 1e-8) -> str | None:
    """None if Crocoddyl's forward dynamics agree with Pinocchio's ABA on Pinocchio's sample
    manipulator, else why not. (crocoddyl 3.2.1 with pin 4.1.0, the pair pip picks without
    the extra's pins, disagree here: a binary mismatch between the two wheels.)"""
    model = pin.buildSampleModelManipulator()
    state = crocoddyl.StateMultibody(model)
    actuation = crocoddyl.ActuationModelFull(state)
    dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, crocoddyl.CostModelSum(state, actuation.nu))
    data = dam.createData()
    x = np.concatenate([pin.neutral(model) + 0.3, 0.1 * np.ones(model.nv)])
    u = 0.5 * np.ones(actuation.nu)
    dam.calc(data, x, u)
    aba = pin.aba(model, model.createData(), x[:model.nq], x[model.nq:], u)
    err = float(np.max(np.abs(np.asarray(data.xout) - aba)))
    if not err <= tol:
        return (f"crocoddyl {crocoddyl.__version__} with pinocchio {pin.__version__}: its forward dynamics differ "
                f"from pinocchio's ABA by {err:.3g} on pinocchio's sample model (a binary mismatch of the wheels)")
    return None


class CrocoddylMPC(PeerController):
    """BoxFDDP per control period, warm-started from the previous (xs, us) shifted."""

    name = "crocoddyl"

    def __init__(self, ocp: OCP, max_iterations: int = 10, th_stop: float = 1e-5):
        super().__init__(ocp)
        s, T, c = ocp.system, ocp.horizon, ocp.cost
        self.state, actuation, self.coords, lb, ub = MODELS[s.name](s)
        self.references = []  # per node: the residuals whose reference follows Xref
        running = []
        for _ in range(T):
            costs = crocoddyl.CostModelSum(self.state, s.m)
            costs.addCost("u", crocoddyl.CostModelResidual(
                self.state, crocoddyl.ActivationModelWeightedQuad(np.diag(c.R) / s.dt),
                crocoddyl.ResidualModelControl(self.state, s.u_goal)), 1.0)
            for key, activation, residual in self._state_costs(s, c.Q):
                costs.addCost(key, crocoddyl.CostModelResidual(self.state, activation, residual), 1.0)
            running.append(self._integrated(actuation, costs, lb, ub, s.dt))
        costs = crocoddyl.CostModelSum(self.state, s.m)
        res = OurStateResidual(self.state, s.m, self.coords, np.linalg.cholesky(c.Qf).T, s.x_goal)
        self.references.append([res])
        costs.addCost("x", crocoddyl.CostModelResidual(self.state, crocoddyl.ActivationModelQuad(s.n), res), 1.0)
        terminal = self._integrated(actuation, costs, lb, ub, 0.0)
        self.problem = crocoddyl.ShootingProblem(self.coords.to_croc(s.x_goal), running, terminal)
        self.solver = crocoddyl.SolverBoxFDDP(self.problem)
        self.solver.th_stop = th_stop
        self.max_iterations = max_iterations
        self._xs = self._us = None

    def _state_costs(self, s, Q):
        """(name, activation, residual) of one node's running state cost, weights divided by dt."""
        w = np.diag(Q) / s.dt
        nu = s.m
        if s.name == "cartpole":  # a Euclidean state: Crocoddyl's state residual is ours, reordered
            res = crocoddyl.ResidualModelState(self.state, self.coords.to_croc(s.x_goal), nu)
            self.references.append([res])
            return [("x", crocoddyl.ActivationModelWeightedQuad(self.coords.to_croc(w)), res)]
        # Native residuals: world position and world-frame velocities are ours exactly (the rate
        # weights are equal, so world and body rates cost the same); the attitude term weighs the
        # rotation vector log(R) instead of the Euler angles, equal to first order.
        fid = self.state.pinocchio.getFrameId("root_joint")
        pos = crocoddyl.ResidualModelFrameTranslation(self.state, fid, s.x_goal[:3], nu)
        vel = crocoddyl.ResidualModelFrameVelocity(self.state, fid, pin.Motion.Zero(), pin.LOCAL_WORLD_ALIGNED, nu)
        rot = crocoddyl.ResidualModelFrameRotation(self.state, fid, np.eye(3), nu)
        self.references.append([pos, vel])
        return [("p", crocoddyl.ActivationModelWeightedQuad(w[0:3]), pos),
                ("v", crocoddyl.ActivationModelWeightedQuad(np.concatenate([w[3:6], w[9:12]])), vel),
                ("R", crocoddyl.ActivationModelWeightedQuad(w[6:9]), rot)]

    def _integrated(self, actuation, costs, lb, ub, dt):
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(self.state, actuation, costs)
        iam = crocoddyl.IntegratedActionModelRK(dam, crocoddyl.RKType.four, dt)
        iam.u_lb, iam.u_ub = lb, ub
        return iam

    def reset(self) -> None:
        super().reset()
        self._xs = self._us = None

    def _set_reference(self, Xref):
        for r, residuals in zip(Xref, self.references):
            for res in residuals:
                if isinstance(res, OurStateResidual):
                    res.s_ref = r
                elif isinstance(res, crocoddyl.ResidualModelState):
                    res.reference = self.coords.to_croc(r)
                elif isinstance(res, crocoddyl.ResidualModelFrameTranslation):
                    res.reference = r[:3]
                else:
                    res.reference = pin.Motion(r[3:6], np.zeros(3))

    def _solve(self, x0, Xref, shift):
        s = self.ocp.system
        self._set_reference(Xref)
        xc0 = self.coords.to_croc(x0)
        self.problem.x0 = xc0
        if shift is None or self._xs is None:
            U = self.ocp.Uref
            X = self.ocp.model.rollout(x0, U)
            xs = [self.coords.to_croc(x) for x in X]
            us = list(U)
        else:
            xs = list(shift_stages(np.array(self._xs), shift))
            us = list(shift_stages(np.array(self._us), shift))
        xs[0] = xc0
        python_s = OurStateResidual.seconds
        self.solver.solve(xs, us, self.max_iterations, False)
        self._xs, self._us = [np.array(x) for x in self.solver.xs], [np.array(u) for u in self.solver.us]
        U = np.array(self._us)
        converged = self.solver.stop <= self.solver.th_stop
        return U, self.solver.cost, self.solver.iter, converged, \
            {"python_residual_ms": (OurStateResidual.seconds - python_s) * 1e3}
