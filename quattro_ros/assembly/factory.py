"""Build controllers from plain options: shared by ``quattro sim``, the benchmarks, the
collector and the MPC node, so every entry point means the same thing by each option.
"""
from __future__ import annotations

import logging
from pathlib import Path

from quattro_ros.control import LQRController, MPCController, SolverSettings
from quattro_ros.control.blend import OutputBlend
from quattro_ros.control.policies import BlendPolicy, LQRPolicy, MPCPolicy
from quattro_ros.control.predictor import NoModelError
from quattro_ros.control.reference import ConstantReference, FigureEight
from quattro_ros.paths import data_dir, models_dir, shown_path
from quattro_ros.systems import DERIVATIVES as CORE_DERIVATIVES, SYSTEMS, InputError, System, check_fd_scheme, \
    get_system
from quattro_ros.systems import make_model as core_model

log = logging.getLogger("quattro")

CONTROLLERS = ("lqr", "ilqr", "ilqr_tf", "blend")
REFERENCES = ("hover", "figure8")
DERIVATIVES = CORE_DERIVATIVES + ("mujoco",)


def resolve_system(system) -> System:
    """A ``System`` from a built-in system's name, the path of a task file (``*.yaml``: a robot from
    its MJCF or URDF, ``sim_bridge.task``), the name of a task file the package ships
    (``robots/<name>.yaml``), or a ``System`` as it is."""
    if isinstance(system, System):
        return system
    from sim_bridge.task import is_task_path, load_task
    if is_task_path(system):
        return load_task(system)
    shipped = data_dir("robots") / f"{system}.yaml"
    if str(system) not in SYSTEMS and shipped.is_file():
        return load_task(shipped)
    return get_system(str(system))


def is_task(system: System) -> bool:
    """Whether ``system`` is a task robot (MuJoCo is its only model)."""
    from sim_bridge.task import TaskSystem
    return isinstance(system, TaskSystem)


def task_record(system: System, given) -> dict | None:
    """What a data sidecar and a model card record of a task robot: its file's path as given and its
    fingerprint (None for a built-in system)."""
    return {"path": str(given), "fingerprint": system.fingerprint} if is_task(system) else None


def make_model(system: System, derivatives: str = "analytic", integrator: str | None = None, threads: int = 1,
               fd_scheme: str = "centered", rollouts: str = "compiled", mj_timers: bool = False):
    """The dynamics model for ``derivatives`` in ``DERIVATIVES``: the systems' own
    (``analytic``, ``fd``) or ``mujoco``, MuJoCo's derivatives of its own plant
    (``sim_bridge.mujoco_model``), which only this floor may choose.

    ``threads``: threads for MuJoCo's batched finite differences (``mujoco`` only; 1 = the
    calling thread). The other providers are single-threaded and ignore it.
    ``fd_scheme``: ``centered`` or ``forward`` differences (``fd`` and ``mujoco``; ``analytic``
    ignores it).
    ``rollouts``: ``compiled`` (the forward pass in C, ``sim_bridge.compiled_rollout``) or ``python``
    (the Python loop it replaced: for comparisons); ``mj_timers``: keep MuJoCo's profiling timers on
    in rollouts and linearizations (the bindings' default, slow; off by default); ``mujoco`` only.

    A task robot has no hand-written model: MuJoCo steps it and ``mjd_transitionFD`` (or the same
    differences batched) linearizes it, whichever ``derivatives`` is asked for.
    """
    if not isinstance(threads, int) or threads < 1:
        raise InputError(f"threads must be an integer >= 1, got {threads!r}")
    centered = check_fd_scheme(fd_scheme)
    if derivatives not in DERIVATIVES:
        raise InputError(f"unknown derivative provider {derivatives!r}; choose one of {', '.join(DERIVATIVES)}")
    if derivatives == "mujoco" or is_task(system):
        try:
            from sim_bridge.mujoco_model import MujocoModel
        except ImportError as exc:
            raise InputError(f"derivatives 'mujoco' need MuJoCo and sim_bridge: {exc}") from exc
        # A task plans with its plan_integrator (the MJCF's unless it says); a built-in system's MuJoCo
        # overlay with its MJCF's.
        return MujocoModel(system, integrator=system.integrator if is_task(system) else None,
                           nthread=threads if threads > 1 else 0, centered=centered, rollouts=rollouts,
                           mj_timers=mj_timers)
    return core_model(system, derivatives, integrator, fd_scheme)


def make_residuals(system: System):
    """A task robot's residuals on its sensors (``sim_bridge.residuals``), or None."""
    if not is_task(system) or not system.residuals:
        return None
    from sim_bridge.residuals import SensorResiduals
    return SensorResiduals(system)


def default_model_path(system_name: str) -> Path:
    """The shipped checkpoint for a system: ``models/<system>``."""
    return models_dir() / system_name


def make_reference(system: System, name: str = "hover"):
    if name == "hover":
        return ConstantReference(system.x_goal)
    if name == "figure8":
        if system.name != "quadrotor":
            raise InputError("the figure-eight reference is for the quadrotor")
        return FigureEight(center=system.x_goal[:3])
    raise InputError(f"unknown reference {name!r}; choose one of {', '.join(REFERENCES)}")


def make_predictor(system: System, settings: SolverSettings, backend: str = "torch", model_path=None,
                   **options):
    """A gain predictor for ``system``, or raise ``PredictorError`` saying why not."""
    from quattro_ros.inference.registry import create_backend
    from quattro_ros.network.checkpoint import expectations
    path = Path(model_path) if model_path else default_model_path(system.name)
    if not path.is_absolute() and not path.exists() and (models_dir().parent / path).exists():
        path = models_dir().parent / path      # "models/<name>" as a params file names it, from any cwd
    if is_task(system) and not path.exists():
        # A new robot has no model until one is trained for it: say how, not only what is missing.
        raise NoModelError(f"no trained model for task {system.name} at {model_path or f'models/{system.name}'}: "
                           f"running exact iLQR (train one with quattro collect/train --system "
                           f"{shown_path(system.task_path)})")
    return create_backend(backend, path, expect=expectations(system, settings.horizon, settings.prompt_len),
                          **options)


def make_mpc(system: System, solver: str = "ilqr", derivatives: str = "analytic", horizon=None, prompt_len=None,
             backend: str = "torch", model_path=None, reference=None, backend_options=None, threads: int = 1,
             fd_scheme: str = "centered", rollouts: str = "compiled", mj_timers: bool = False, **settings):
    """An MPC controller; for ``ilqr_tf`` a predictor that fails to load leaves exact iLQR running.

    ``threads``: threads of the derivative provider (MuJoCo's batched finite differences);
    ``fd_scheme``: its finite differences, ``centered`` or ``forward``; ``rollouts``, ``mj_timers``:
    MuJoCo's forward pass compiled or in Python, its profiling timers kept or paused (``make_model``).

    Returns (mpc, notes) where notes lists what degraded, for the caller to report.
    """
    notes = []
    s = SolverSettings(horizon=horizon or system.default_horizon, solver=solver,
                       prompt_len=prompt_len or system.default_prompt_len, **settings)
    predictor = None
    if solver == "ilqr_tf":
        try:
            predictor = make_predictor(system, s, backend, model_path, **(backend_options or {}))
        except NoModelError as exc:
            notes.append(str(exc))
            log.warning(notes[-1])
        except Exception as exc:  # any failure to load leaves the exact solver in charge
            notes.append(f"inference backend '{backend}' unavailable, running exact iLQR: {exc}")
            log.warning(notes[-1])
    mpc = MPCController(system, make_model(system, derivatives, threads=threads, fd_scheme=fd_scheme,
                                           rollouts=rollouts, mj_timers=mj_timers), s, predictor,
                        reference, make_residuals(system))
    return mpc, notes


def make_lqr(system: System) -> LQRController:
    """LQR around the system's goal (``System.lqr_cost``), on its own model: the blend's other half."""
    return LQRController(make_model(system), system.lqr_cost, system.x_goal, system.u_goal, system.u_min,
                         system.u_max)


def make_policy(system_name, controller: str, derivatives: str = "analytic", backend: str = "torch",
                model_path=None, reference: str = "hover", eps_low=None, eps_high=None, warmup=True,
                backend_options=None, **settings):
    """(policy, mpc_or_None, notes) for ``controller`` in ``CONTROLLERS``; ``system_name``: anything
    ``resolve_system`` takes."""
    if controller not in CONTROLLERS:
        raise InputError(f"unknown controller {controller!r}; choose one of {', '.join(CONTROLLERS)}")
    system = resolve_system(system_name)
    ref = make_reference(system, reference)
    lqr = make_lqr(system)
    if controller == "lqr":
        return LQRPolicy(lqr, ref), None, []
    solver = "ilqr" if controller == "ilqr" else "ilqr_tf"
    mpc, notes = make_mpc(system, solver, derivatives, backend=backend, model_path=model_path, reference=ref,
                          backend_options=backend_options, **settings)
    if warmup:
        mpc.warmup()
    if controller == "blend":
        return BlendPolicy(mpc, lqr, OutputBlend.for_system(system, eps_low, eps_high)), mpc, notes
    return MPCPolicy(mpc), mpc, notes
