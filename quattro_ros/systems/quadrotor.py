"""Quadrotor: a rigid body pushed by four rotors.

State ``x = [p (3), v (3), roll, pitch, yaw, w (3)]``: position and velocity
in the world frame (ENU, z up, m and m/s), ZYX Euler angles with
``R = Rz(yaw) Ry(pitch) Rx(roll)`` (rad), and body angular rates (rad/s).
Input ``u = [f1, f2, f3, f4]``, rotor thrusts in N along body z.

Mass, inertia, rotor positions and yaw coefficients are read from
sim_bridge/assets/quadrotor.xml (with the XML parser, not MuJoCo), so the
MPC's model and the simulated plant are the same body.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numba as nb
import numpy as np

from ..paths import mjcf_path
from .base import BLEND_THRESHOLDS, QuadraticCost, System

GRAVITY = 9.81
HOVER_HEIGHT = 0.5
STATE_NAMES = ("px", "py", "pz", "vx", "vy", "vz", "roll", "pitch", "yaw", "wx", "wy", "wz")
INPUT_NAMES = ("thrust1", "thrust2", "thrust3", "thrust4")


def read_mjcf(path: Path | None = None) -> dict:
    """Body parameters from the quadrotor MJCF: mass, diagonal inertia, rotors, limits."""
    path = Path(path) if path else mjcf_path("quadrotor")
    root = ET.parse(path).getroot()
    body = next((b for b in root.iter("body") if b.find("freejoint") is not None), None)
    if body is None:
        raise ValueError(f"{path}: no body with a <freejoint>")
    inertial = body.find("inertial")
    if inertial is None or "diaginertia" not in inertial.attrib:
        raise ValueError(f"{path}: the free body needs an <inertial> with mass and diaginertia")
    if any(abs(float(v)) > 1e-12 for v in inertial.get("pos", "0 0 0").split()):
        raise ValueError(f"{path}: the inertial frame must sit at the body origin")
    sites = {s.get("name"): np.array([float(v) for v in s.get("pos", "0 0 0").split()]) for s in body.iter("site")}
    rotors, yaw, lo, hi = [], [], [], []
    for act in root.find("actuator"):
        gear = [float(v) for v in act.get("gear", "1 0 0 0 0 0").split()] + [0.0] * 6
        if act.get("site") not in sites or abs(gear[2] - 1.0) > 1e-12:
            raise ValueError(f"{path}: actuator {act.get('name')} must push along its site's z axis")
        rotors.append(sites[act.get("site")][:2])
        yaw.append(gear[5])
        lo_i, hi_i = (float(v) for v in act.get("ctrlrange").split())
        lo.append(lo_i)
        hi.append(hi_i)
    return {
        "mass": float(inertial.get("mass")),
        "inertia": np.array([float(v) for v in inertial.get("diaginertia").split()]),
        "rotor_xy": np.array(rotors),
        "yaw_coeff": np.array(yaw),
        "u_min": np.array(lo),
        "u_max": np.array(hi),
    }


def pack_params(body: dict) -> np.ndarray:
    """p = [mass, Ixx, Iyy, Izz, g, x1..x4, y1..y4, c1..c4]."""
    return np.concatenate([[body["mass"]], body["inertia"], [GRAVITY],
                           body["rotor_xy"][:, 0], body["rotor_xy"][:, 1], body["yaw_coeff"]])


@nb.njit(cache=True)
def _torques(u, p):
    tx = ty = tz = 0.0
    for i in range(4):
        tx += p[9 + i] * u[i]
        ty -= p[5 + i] * u[i]
        tz += p[13 + i] * u[i]
    return tx, ty, tz


@nb.njit(cache=True, inline="always")
def _rates(x, u, p, sphi, cphi, sth, cth, spsi, cpsi, out):
    """xdot from the state, the input and the angles' sines and cosines."""
    mass, Ix, Iy, Iz, g = p[0], p[1], p[2], p[3], p[4]
    w1, w2, w3 = x[9], x[10], x[11]
    a = (u[0] + u[1] + u[2] + u[3]) / mass
    out[0], out[1], out[2] = x[3], x[4], x[5]
    out[3] = a * (cpsi * sth * cphi + spsi * sphi)
    out[4] = a * (spsi * sth * cphi - cpsi * sphi)
    out[5] = a * cth * cphi - g
    tth = sth / cth
    out[6] = w1 + sphi * tth * w2 + cphi * tth * w3
    out[7] = cphi * w2 - sphi * w3
    out[8] = (sphi * w2 + cphi * w3) / cth
    tx, ty, tz = _torques(u, p)
    out[9] = (tx - (Iz - Iy) * w2 * w3) / Ix
    out[10] = (ty - (Ix - Iz) * w1 * w3) / Iy
    out[11] = (tz - (Iy - Ix) * w1 * w2) / Iz


@nb.njit(cache=True)
def dynamics(x, u, p, out):
    phi, th, psi = x[6], x[7], x[8]
    _rates(x, u, p, np.sin(phi), np.cos(phi), np.sin(th), np.cos(th), np.sin(psi), np.cos(psi), out)


@nb.njit(cache=True)
def jacobian(x, u, p, out, fx, fu):
    mass, Ix, Iy, Iz = p[0], p[1], p[2], p[3]
    phi, th, psi = x[6], x[7], x[8]
    w1, w2, w3 = x[9], x[10], x[11]
    sphi, cphi = np.sin(phi), np.cos(phi)
    sth, cth = np.sin(th), np.cos(th)
    spsi, cpsi = np.sin(psi), np.cos(psi)
    _rates(x, u, p, sphi, cphi, sth, cth, spsi, cpsi, out)  # xdot shares the trigonometry
    a = (u[0] + u[1] + u[2] + u[3]) / mass
    fx[0, 3] = fx[1, 4] = fx[2, 5] = 1.0
    # Thrust direction R e3 and its derivatives by roll, pitch, yaw.
    r0 = cpsi * sth * cphi + spsi * sphi
    r1 = spsi * sth * cphi - cpsi * sphi
    r2 = cth * cphi
    fx[3, 6] = a * (-cpsi * sth * sphi + spsi * cphi)
    fx[4, 6] = a * (-spsi * sth * sphi - cpsi * cphi)
    fx[5, 6] = a * (-cth * sphi)
    fx[3, 7] = a * cpsi * cth * cphi
    fx[4, 7] = a * spsi * cth * cphi
    fx[5, 7] = -a * sth * cphi
    fx[3, 8] = a * (-spsi * sth * cphi + cpsi * sphi)
    fx[4, 8] = a * r0
    # Euler rates W(phi, theta) w.
    tth = sth / cth
    q = sphi * w2 + cphi * w3
    fx[6, 6] = (cphi * w2 - sphi * w3) * tth
    fx[7, 6] = -sphi * w2 - cphi * w3
    fx[8, 6] = (cphi * w2 - sphi * w3) / cth
    fx[6, 7] = q / (cth * cth)
    fx[8, 7] = q * sth / (cth * cth)
    fx[6, 9], fx[6, 10], fx[6, 11] = 1.0, sphi * tth, cphi * tth
    fx[7, 10], fx[7, 11] = cphi, -sphi
    fx[8, 10], fx[8, 11] = sphi / cth, cphi / cth
    # Euler's rotation equations with a diagonal inertia.
    fx[9, 10] = -(Iz - Iy) * w3 / Ix
    fx[9, 11] = -(Iz - Iy) * w2 / Ix
    fx[10, 9] = -(Ix - Iz) * w3 / Iy
    fx[10, 11] = -(Ix - Iz) * w1 / Iy
    fx[11, 9] = -(Iy - Ix) * w2 / Iz
    fx[11, 10] = -(Iy - Ix) * w1 / Iz
    for i in range(4):
        fu[3, i] = r0 / mass
        fu[4, i] = r1 / mass
        fu[5, i] = r2 / mass
        fu[9, i] = p[9 + i] / Ix
        fu[10, i] = -p[5 + i] / Iy
        fu[11, i] = p[13 + i] / Iz


def make_system(mjcf: Path | None = None) -> System:
    body = read_mjcf(mjcf)
    hover = body["mass"] * GRAVITY / 4.0
    goal = np.zeros(12)
    goal[2] = HOVER_HEIGHT
    return System(
        name="quadrotor",
        n=len(STATE_NAMES),
        m=len(INPUT_NAMES),
        dt=0.01,
        state_names=STATE_NAMES,
        input_names=INPUT_NAMES,
        u_min=body["u_min"],
        u_max=body["u_max"],
        cost=QuadraticCost(Q=np.diag([10, 10, 50, 1, 1, 1, 10, 10, 50, 1, 1, 1.0]), R=0.01 * np.eye(4),
                           Qf=np.diag([100, 100, 500, 10, 10, 10, 100, 100, 500, 10, 10, 10.0])),
        x_goal=goal,
        u_goal=np.full(4, hover),
        params=pack_params(body),
        start=np.array([0.2, -0.2, 0.3, 0.0, 0.0, 0.0, 0.1, -0.1, 0.3, 0.0, 0.0, 0.0]),
        control_period=0.02,
        scenario_s=10.0,
        default_horizon=50,
        default_prompt_len=1,
        blend_thresholds=BLEND_THRESHOLDS,
        integrator="rk4",
    )
