"""A recorded closed-loop run: the states the replay benchmarks and the control MSE are measured at."""
from __future__ import annotations

import numpy as np

from quattro_ros.assembly.factory import make_mpc, make_reference, resolve_system


def record_states(system_name: str, count: int, base: dict | None = None):
    """States and times of a closed-loop exact-iLQR run on the analytic model (a task robot's: MuJoCo),
    the replay script; ``base``: ``make_mpc`` keywords of the MPC's settings (a bench's ``-p``)."""
    system = resolve_system(system_name)
    kw = {**(base or {}), "derivatives": "analytic"}
    if isinstance(kw.get("reference"), str):
        kw["reference"] = make_reference(system, kw["reference"])
    mpc, _ = make_mpc(system, "ilqr", **kw)
    model = mpc.model
    dt, sub = system.control_period, int(round(system.control_period / system.dt))
    x, xs, ts = system.start.copy(), [], []
    for i in range(count):
        xs.append(x.copy())
        ts.append(i * dt)
        u = mpc.solve(x, i * dt).u
        for _ in range(sub):
            x = model.step(x, u)
    return np.array(xs), np.array(ts)
