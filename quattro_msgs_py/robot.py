"""``contract_for(system)``: the graph's messages for one robot, with its names taken from the system.

The two built-in systems keep their fixed messages (``conversions``: the cart-pole's
JointState, the quadrotor's Odometry). A task robot (``sim_bridge.task.TaskSystem``) is
described by its MJCF, and so is its contract:

- ``state``: ``sensor_msgs/JointState`` of its hinge and slide joints, by the MJCF's joint
  names, ``position`` = qpos, ``velocity`` = qvel. Readers match joints by name in any order
  and ignore joints the task does not have (``/joint_states`` of a ros2_control
  ``joint_state_broadcaster`` works as it is).
- a free-floating base (a free joint on a body of the world) also goes out on ``odom``:
  ``nav_msgs/Odometry``, frame ``world``, child the base body's name, twist in the child frame
  (REP 105). A state is complete when both halves have arrived: the JointState with the newest
  Odometry at most one control period older (the simulator stamps both alike).
- ``command`` / ``mpc/command``: one effort per actuator in the MJCF's order, the layout's label
  the actuators' names joined by commas. A reader accepts the same names in another order (a
  ``forward_command_controller``'s joint order, ``command_joints``), joint names for actuators
  on joints, or no label (then the array is in the MJCF's order).
- ``mpc/solution``: ``effort`` by actuator name, as for the built-in systems.
- ``reference``: label ``targets`` with the residuals' targets (task order, concatenated), or
  label ``reference`` with a goal as ``qpos`` then ``qvel`` (nq + nv values).
- ``mpc/predicted_path``: the positions of the task's ``path_site`` over the plan.
"""
from __future__ import annotations

import numpy as np

from quattro_ros.systems.rotations import quat_to_mat

from . import conversions as cv, topics
from .conversions import MessageError

ODOM = "odom"
STAMP_SLACK_S = 1e-6      # float seconds: stamps of one instant may differ by this much rounding


class BuiltinContract:
    """The cart-pole's and quadrotor's messages (``conversions``)."""

    def __init__(self, system):
        self.system = system
        name = system.name
        self.state_topics = ((topics.STATE, topics.STATE_TYPES[name]),)
        self.label = topics.COMMAND_LABELS[name]
        self.actuators = topics.ACTUATORS[name]
        self.reference_size = system.n

    def state_messages(self, types, x, stamp):
        return ((topics.STATE, cv.state_to_msg(self.system.name, types, x, stamp)),)

    def reader(self):
        name = self.system.name
        return _Reader(lambda msg: cv.msg_to_state(name, msg))

    def command_message(self, types, u, order=None):
        return cv.command_to_msg(types, u, self.label)

    def read_command(self, msg):
        return cv.msg_to_command(msg, self.system.m, self.label)

    def read_reset(self, msg):
        """The state a ``reset`` asks for, or None (empty: the simulator's own initial state)."""
        return cv.msg_to_reset(msg, self.system.n)

    def user_state(self, values) -> np.ndarray:
        """A state as users give it (``initial_state``): our state order, n values."""
        return cv._vector(f"{self.system.name} state", values, self.system.n)

    def read_reference(self, msg):
        """('state', x) from a ``reference`` message."""
        return "state", cv.multiarray_to_array(msg, self.system.n, "reference", what="reference")

    def path(self, X):
        """Positions [T+1, 3] of the plan for ``mpc/predicted_path``, or None (no path)."""
        return X[:, :3] if self.system.name == "quadrotor" else None


class _Reader:
    """One subscriber's state decoder: ``read(msg) -> x`` (or None while half a state is in)."""

    def __init__(self, decode):
        self.read = decode


class TaskContract:
    """A task robot's messages (module docstring)."""

    def __init__(self, system):
        import mujoco

        self.system = system
        self.model = model = system.compile()
        self.map = system.state_map(model)
        self.actuators = tuple(system.actuator_names)
        self.label = ",".join(self.actuators)
        self.joints, self.qadr, self.vadr = [], [], []
        self.base = None                       # (body name, qpos address, dof address) of a free root
        for j, name in enumerate(system.joint_names):
            kind = int(model.jnt_type[j])
            if kind == int(mujoco.mjtJoint.mjJNT_FREE) and model.body_parentid[model.jnt_bodyid[j]] == 0 \
                    and self.base is None:
                body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.jnt_bodyid[j]) or "base_link"
                self.base = (body, model.jnt_qposadr[j], model.jnt_dofadr[j])
            elif kind in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                if not name:
                    raise ValueError(f"{system.name}: joint {j} has no name; the graph names joints by the MJCF")
                self.joints.append(name)
                self.qadr.append(model.jnt_qposadr[j])
                self.vadr.append(model.jnt_dofadr[j])
            else:
                raise ValueError(f"{system.name}: joint {name or j} is a ball joint or a free joint below the "
                                 "root, which JointState and Odometry cannot carry")
        self.qadr, self.vadr = np.array(self.qadr, dtype=int), np.array(self.vadr, dtype=int)
        self.state_topics = ((ODOM, topics.ODOMETRY),) if self.base else ()
        self.state_topics += ((topics.STATE, topics.JOINT_STATE),)
        # Actuator i may also be named by the joint it drives (forward_command_controller's joints).
        self.aliases = {}
        for i, a in enumerate(self.actuators):
            self.aliases[a] = i
            if model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT:
                jn = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.actuator_trnid[i, 0])
                if jn:
                    self.aliases.setdefault(jn, i)
        self.n_targets = sum(r.rows[1] - r.rows[0] for r in system.residuals)
        self.reference_size = self.map.nq + self.map.nv
        self._site = None
        if system.path_site:
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, system.path_site)
            self._site = ("site", sid) if sid >= 0 else \
                ("body", mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, system.path_site))
            self._data = mujoco.MjData(model)

    # -- state -----------------------------------------------------------------------------------
    def state_messages(self, types, x, stamp):
        qpos, qvel = np.empty(self.map.nq), np.empty(self.map.nv)
        self.map.to_mj(np.asarray(x, dtype=float), qpos, qvel)
        out = []
        if self.base:
            out.append((ODOM, self._odometry(types, qpos, qvel, stamp)))
        msg = types.JointState()
        cv._header(msg, "", stamp)
        msg.name = list(self.joints)
        msg.position = [float(v) for v in qpos[self.qadr]]
        msg.velocity = [float(v) for v in qvel[self.vadr]]
        msg.effort = []
        out.append((topics.STATE, msg))
        return tuple(out)

    def _odometry(self, types, qpos, qvel, stamp):
        body, qa, va = self.base
        msg = types.Odometry()
        cv._header(msg, cv.WORLD_FRAME, stamp)
        msg.child_frame_id = body
        p = msg.pose.pose.position
        p.x, p.y, p.z = (float(v) for v in qpos[qa:qa + 3])
        w, x, y, z = qpos[qa + 3:qa + 7] / np.linalg.norm(qpos[qa + 3:qa + 7])
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = float(x), float(y), float(z), float(w)
        v_body = quat_to_mat(np.array([w, x, y, z])).T @ qvel[va:va + 3]   # MuJoCo: world-frame linear velocity
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
        lin.x, lin.y, lin.z = (float(v) for v in v_body)
        ang.x, ang.y, ang.z = (float(v) for v in qvel[va + 3:va + 6])
        return msg

    def reader(self):
        return _TaskReader(self)

    def decode_joints(self, msg):
        names = list(msg.name)
        if len(set(names)) != len(names):
            raise MessageError(f"JointState names repeat: {names}")
        missing = [j for j in self.joints if j not in names]
        if missing:
            raise MessageError(f"JointState lacks the joints {missing} (it has {names})")
        position = cv._checked("JointState.position", msg.position, len(names))
        velocity = cv._checked("JointState.velocity", msg.velocity, len(names))
        idx = [names.index(j) for j in self.joints]
        return position[idx], velocity[idx]

    def decode_base(self, msg):
        pose, twist = msg.pose.pose, msg.twist.twist
        p = cv._checked("Odometry.pose.position", [pose.position.x, pose.position.y, pose.position.z], 3)
        q = cv._checked("Odometry.pose.orientation",
                        [pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z], 4)
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-3:
            raise MessageError(f"Odometry.pose.orientation has norm {norm:.6g}, expected a unit quaternion")
        q = q / norm
        v = cv._checked("Odometry.twist.linear", [twist.linear.x, twist.linear.y, twist.linear.z], 3)
        w = cv._checked("Odometry.twist.angular", [twist.angular.x, twist.angular.y, twist.angular.z], 3)
        return p, q, quat_to_mat(q) @ v, w

    def assemble(self, joints, base) -> np.ndarray:
        qpos, qvel = self.system.origin.copy(), np.zeros(self.map.nv)
        qpos[self.qadr], qvel[self.vadr] = joints
        if base is not None:
            _, qa, va = self.base
            p, q, v, w = base
            qpos[qa:qa + 3], qpos[qa + 3:qa + 7], qvel[va:va + 3], qvel[va + 3:va + 6] = p, q, v, w
        return self.map.from_mj(qpos, qvel, np.empty(self.system.n))

    # -- commands, references, paths ---------------------------------------------------------------
    def order(self, names) -> np.ndarray:
        """Actuator indices of ``names`` (actuator or joint names, every actuator once)."""
        idx = [self.aliases.get(n) for n in names]
        if None in idx or sorted(idx) != list(range(len(self.actuators))):
            raise ValueError(f"command names {list(names)} are not the actuators {list(self.actuators)} "
                             "(or the joints they drive) in some order")
        return np.array(idx, dtype=int)

    def command_message(self, types, u, order=None):
        """``u`` in the MJCF's actuator order -> Float64MultiArray, reordered to ``order`` (names) if given."""
        u = np.asarray(u, dtype=float)
        if order is None:
            return cv.array_to_multiarray(types, u, self.label)
        return cv.array_to_multiarray(types, u[self.order(order)], ",".join(order))

    def read_command(self, msg):
        dims = list(msg.layout.dim)
        label = dims[0].label if dims else ""
        u = cv.multiarray_to_array(msg, self.system.m, what="command")
        if not label or label == self.label:
            return u
        try:
            idx = self.order(label.split(","))
        except ValueError as exc:
            raise MessageError(str(exc)) from None
        out = np.empty_like(u)
        out[idx] = u
        return out

    def read_reset(self, msg):
        """The state a ``reset`` asks for (qpos then qvel, nq + nv values), or None when empty."""
        values = cv.msg_to_reset(msg, self.reference_size)
        return None if values is None else self.state_from_mj(values)

    def user_state(self, values) -> np.ndarray:
        """A state as users give it (``initial_state``, ``--x0``): qpos then qvel, nq + nv values."""
        return self.state_from_mj(cv._vector(f"{self.system.name} qpos, qvel", values, self.reference_size))

    def state_from_mj(self, values) -> np.ndarray:
        """``qpos`` then ``qvel`` (nq + nv values) -> the state ``x``."""
        nq = self.map.nq
        return self.map.from_mj(np.asarray(values[:nq], float), np.asarray(values[nq:], float),
                                np.empty(self.system.n))

    def read_reference(self, msg):
        """('targets', values) or ('state', x) from a ``reference`` message (module docstring)."""
        dims = list(msg.layout.dim)
        if dims and dims[0].label == "targets":
            if not self.n_targets:
                raise MessageError(f"reference targets for {self.system.name}, which has no residuals")
            return "targets", cv.multiarray_to_array(msg, self.n_targets, what="reference targets")
        values = cv.multiarray_to_array(msg, self.reference_size, "reference", what="reference (qpos, qvel)")
        return "state", self.state_from_mj(values)

    def path(self, X):
        if self._site is None:
            return None
        import mujoco
        kind, i = self._site
        d, out = self._data, np.empty((X.shape[0], 3))
        for t, x in enumerate(X):
            self.map.to_mj(x, d.qpos, d.qvel)
            mujoco.mj_kinematics(self.model, d)
            out[t] = d.site_xpos[i] if kind == "site" else d.xpos[i]
        return out


class _TaskReader:
    """Pairs a free base's Odometry with the JointState of the same instant (``TaskContract``)."""

    def __init__(self, contract: TaskContract):
        self.c = contract
        self.base = None           # (stamp, decoded) of the newest Odometry
        self.tolerance = contract.system.control_period + STAMP_SLACK_S

    def read(self, msg):
        c = self.c
        if hasattr(msg, "child_frame_id"):
            self.base = (cv.stamp_seconds(msg.header.stamp), c.decode_base(msg))
            return None
        joints = c.decode_joints(msg)
        if c.base is None:
            return c.assemble(joints, None)
        stamp = cv.stamp_seconds(msg.header.stamp)
        if self.base is None or not 0.0 <= stamp - self.base[0] <= self.tolerance:
            raise MessageError(f"no Odometry of the base within {self.tolerance:.3f} s before this JointState "
                               f"(stamp {stamp:.6f})" + ("" if self.base is None else
                                                         f"; the newest is stamped {self.base[0]:.6f}"))
        return c.assemble(joints, self.base[1])


def contract_for(system):
    """The message contract of ``system``: ``BuiltinContract`` or, for a task robot, ``TaskContract``."""
    return TaskContract(system) if getattr(system, "task_path", "") else BuiltinContract(system)
