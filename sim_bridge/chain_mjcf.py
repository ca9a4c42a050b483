"""An n-link planar chain of any size, as an MJCF and its task file: the robot family on which
``quattro bench chain`` measures where learned gains start to pay as ``nv`` grows.

The chain hangs from a fixed pivot in gravity, ``n`` equal links on hinges about one axis, a motor
on every hinge (``nq = nv = nu = n``); the task swings it from hanging straight down, at rest, to a
gentle arc (every hinge at ``ARC / n``, so the last link ends up ``ARC`` rad from the vertical
whatever ``n``) and holds it there. Each motor takes a control in [-1, 1] and its gear is
``TORQUE_MARGIN`` times the largest weight it can ever carry (every link below it horizontal), so
the goal's holding controls are inside the range for every ``n`` and one control weight fits all
motors. Contacts are off (a chain's links only touch when it folds).

``python -m sim_bridge.chain_mjcf --links 2 4 8 12 16 --out robots`` writes ``chain_<n>.xml`` and
``chain_<n>.yaml``; the bytes depend on ``n`` alone, so a model card's task fingerprint stays valid
when the files are written again.
"""
from __future__ import annotations

import argparse
from pathlib import Path

LINK_LENGTH = 0.2      # m
LINK_MASS = 0.1        # kg
RADIUS = 0.02          # m, the capsules' radius
DAMPING = 0.02         # N m s / rad at every hinge
ARMATURE = 0.002       # kg m^2: a motor's rotor inertia, which keeps the light tip links' modes slow
GRAVITY = 9.81
ARC = 1.2              # rad: the last link's angle from the vertical at the goal
TORQUE_MARGIN = 1.5
TIMESTEP = 0.01        # s, MuJoCo's
# The plan step is the control period: a plan that changes its control every 10 ms while the MPC holds
# each for 20 ms excites the long chains' fast modes (12 links chatter and drift off the goal).
PLAN_STEP = 0.02       # s
HORIZON = 25
CONTROL_PERIOD = PLAN_STEP
DURATION = 3.0         # s


def torque_limit(n: int, i: int) -> float:
    """Hinge ``i``'s largest torque, its motor's gear: ``TORQUE_MARGIN`` x the weight of the ``n - i`` links below
    it held horizontal, m g l (n - i)^2 / 2."""
    return TORQUE_MARGIN * LINK_MASS * GRAVITY * LINK_LENGTH * (n - i) ** 2 / 2


def chain_mjcf(n: int) -> str:
    """The MJCF of an ``n``-link chain hanging from a pivot at height ``(n + 1) l``."""
    if n < 1:
        raise ValueError(f"a chain needs at least one link, got {n}")
    indent = "  "
    bodies, closes = [], []
    for i in range(n):
        pad = indent * (i + 2)
        pos = f"0 0 {(n + 1) * LINK_LENGTH:g}" if i == 0 else f"0 0 {-LINK_LENGTH:g}"
        bodies.append(f'{pad}<body name="link{i}" pos="{pos}">\n'
                      f'{pad}  <joint name="hinge{i}"/>\n'
                      f'{pad}  <geom fromto="0 0 0 0 0 {-LINK_LENGTH:g}" mass="{LINK_MASS:g}"/>')
        closes.append(f"{pad}</body>")
    tip_pad = indent * (n + 2)
    bodies.append(f'{tip_pad}<site name="tip" pos="0 0 {-LINK_LENGTH:g}"/>')
    motors = "\n".join(f'    <motor name="motor{i}" joint="hinge{i}" gear="{torque_limit(n, i):.6g}" ctrlrange="-1 1"/>'
                       for i in range(n))
    return (f'<mujoco model="chain_{n}">\n'
            f'  <!-- Written by sim_bridge/chain_mjcf.py: {n} links hanging from a pivot, a motor on each hinge. -->\n'
            f'  <option timestep="{TIMESTEP:g}" gravity="0 0 {-GRAVITY:g}">\n'
            f'    <flag contact="disable"/>\n'
            f'  </option>\n'
            f'  <default>\n'
            f'    <joint type="hinge" axis="0 1 0" damping="{DAMPING:g}" armature="{ARMATURE:g}"/>\n'
            f'    <geom type="capsule" size="{RADIUS:g}"/>\n'
            f'  </default>\n'
            f'  <worldbody>\n'
            + "\n".join(bodies) + "\n" + "\n".join(reversed(closes)) + "\n"
            f'  </worldbody>\n'
            f'  <actuator>\n{motors}\n  </actuator>\n'
            f'  <sensor>\n    <framepos name="tip_pos" objtype="site" objname="tip"/>\n  </sensor>\n'
            f'</mujoco>\n')


def chain_task(n: int) -> str:
    """The task file of ``chain_<n>.xml``: hanging at rest -> the arc, held for a second."""
    goal = ", ".join(f"{ARC / n:.6g}" for _ in range(n))
    start = ", ".join("0" for _ in range(n))
    return (f"# Written by sim_bridge/chain_mjcf.py: a {n}-link chain swings from hanging down to an arc\n"
            f"# (every hinge at {ARC:g}/{n} rad) and holds it. Exact iLQR linearizes every solve (forward\n"
            f"# differences: {2 * n} + {n} perturbed plan steps per plan step); `quattro bench chain` adds chord\n"
            f"# steps and iLQR-TF.\n"
            f"mjcf: chain_{n}.xml\n"
            f"goal: {{qpos: [{goal}]}}\n"
            f"start: {{qpos: [{start}]}}\n"
            f"horizon: {HORIZON}\n"
            f"plan_step: {PLAN_STEP:g}\n"
            f"control_period: {CONTROL_PERIOD:g}\n"
            f"weights:\n  qpos: 1.0\n  qvel: 0.1\n  ctrl: 0.01\n"
            f"success: {{state_error: 0.05, hold_s: 1.0}}\n"
            f"duration: {DURATION:g}\n"
            f"path_site: tip\n"
            f"mpc: {{fd_scheme: forward}}\n")


def write_chain(n: int, directory) -> Path:
    """Write ``chain_<n>.xml`` and ``chain_<n>.yaml`` into ``directory``; the task file's path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / f"chain_{n}.xml").write_text(chain_mjcf(n))
    task = directory / f"chain_{n}.yaml"
    task.write_text(chain_task(n))
    return task


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, nargs="+", required=True)
    ap.add_argument("--out", default="robots", help="folder for chain_<n>.xml and chain_<n>.yaml")
    args = ap.parse_args(argv)
    for n in args.links:
        print(write_chain(n, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
