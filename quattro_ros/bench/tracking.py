"""``quattro bench tracking``: the quadrotor's figure-eight under each split of the horizon
between iLQR and the transformer (the paper's Fig. quad-traj), side by side in one run.

Splits: exact iLQR over the whole horizon, iLQR(T), and iLQR over p steps with the
transformer predicting the other T - p, iLQR(p)+TF(T-p), for each prompt length p of
``SPLITS`` with every quadrotor model of that prompt length (models/, models/sweep/); a p
that has no model takes the nearest one that has, and the section says so. Analytic
derivatives, the torch backend. Every configuration flies the same lap from the same
start (hovering at rest at the figure's centre), the configurations taking turns lap by
lap for ``--runs`` laps, so that a shared machine's drift weighs on all alike.

Per split: the position's tracking RMSE (``control.metrics``: after the first 2 s), its
worst error, iterations per solve, the share of them the transformer carried, exact
fallbacks, and the solve time per control period (median, p99). ``--params-file`` and ``-p`` give
mpc_node's other settings (``bench/mpc_settings.py``: the solver's iterations, tolerance, refreshes,
recycling ...); the split, its model, the derivatives, the backend, the horizon and the reference are the
bench's own (``OWNED``).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from quattro_ros.control.policies import MPCPolicy
from quattro_ros.paths import models_dir
from quattro_ros.systems import InputError, get_system
from quattro_ros.bench import mpc_settings
from quattro_ros.markdown import table

SYSTEM = "quadrotor"
SPLITS = (10, 1)    # prompt lengths besides exact iLQR: the paper's iLQR(10)+TF(40) and iLQR(1)+TF(49)
DERIVATIVES = "analytic"
FIGURE = "tracking_fig8.png"
# mpc_node's parameters this bench sets itself, and how
OWNED = {"solver": "exact iLQR beside every split", "derivatives": DERIVATIVES, "inference_backend": "torch",
         "prompt_len": "each split's", "model_path": "every model of the split's prompt length",
         "horizon": "the system's, the models'", "reference": "figure8"}


def models_by_prompt(system_name: str) -> dict:
    """Prompt length -> checkpoints of ``system_name`` at its default horizon (models/, models/sweep/)."""
    horizon = get_system(system_name).default_horizon
    out = {}
    paths = sorted(models_dir().glob(f"{system_name}*")) + sorted((models_dir() / "sweep").glob(f"{system_name}_p*"))
    for path in paths:
        card_file = path / "model_card.json"
        if not card_file.is_file():
            continue
        card = json.loads(card_file.read_text())
        if card.get("system") == system_name and int(card.get("horizon", -1)) == horizon:
            out.setdefault(int(card["prompt_len"]), []).append(path)
    return out


def resolve_splits(wanted, available: dict) -> list:
    """(wanted p, p used, models) per wanted prompt length; a p without a model takes the nearest with one
    (the shorter prompt on a tie)."""
    if not available:
        raise InputError(f"no {SYSTEM} model with a model_card.json under {models_dir()} (train one: quattro train)")
    out = []
    for p in wanted:
        used = min(available, key=lambda q: (abs(q - p), q))
        out.append((p, used, available[used]))
    return out


def val_mse(path: Path):
    """The validation MSE of normalized gains on a model's card (None where the card has none)."""
    return json.loads((path / "model_card.json").read_text()).get("metrics", {}).get("val_mse_normalized")


def split_label(horizon: int, prompt_len: int | None) -> str:
    return f"iLQR({horizon}) exact" if prompt_len is None else f"iLQR({prompt_len})+TF({horizon - prompt_len})"


def configurations(splits, base: dict | None = None) -> list:
    """(label, prompt_len or None, model path or None, mpc) for exact iLQR and every split's models;
    ``base``: mpc_node's settings under the bench's own (``mpc_settings.base_keywords``)."""
    from quattro_ros.assembly.factory import make_reference

    system = get_system(SYSTEM)
    T = system.default_horizon
    own = dict(derivatives=DERIVATIVES, backend="torch", horizon=T, reference=make_reference(system, "figure8"))
    exact, _ = mpc_settings.build(system, "ilqr", base or {}, **own)
    out = [(split_label(T, None), None, None, exact)]
    for _, p, paths in splits:
        for path in paths:
            mpc, notes = mpc_settings.build(system, "ilqr_tf", base or {}, prompt_len=p, model_path=path, **own)
            if notes:     # a model that cannot load would fly exact iLQR under a TF label
                raise InputError(f"{path}: {notes[0]}")
            out.append((f"{split_label(T, p)} {path.name}", p, path, mpc))
    return out


def fly(configs, laps: int, duration: float | None = None) -> tuple:
    """Every configuration flies ``laps`` laps (one lap = the reference's period unless ``duration``),
    taking turns lap by lap. Returns (per-configuration results, the first lap's run per label)."""
    from sim_bridge.closed_loop import run_closed_loop
    system = get_system(SYSTEM)
    x0 = system.x_goal.copy()
    logs = {label: {"ms": [], "its": [], "predicted": 0, "fallbacks": 0, "rmse": [], "worst": []}
            for label, *_ in configs}
    first = {}
    for label, _, _, mpc in configs:
        mpc.warmup()
    for lap in range(laps):
        for label, _, _, mpc in configs:
            mpc.reset()
            seconds = duration or 2 * np.pi / mpc.reference.w
            run = run_closed_loop(system, MPCPolicy(mpc), x0, seconds, reference=mpc.reference)
            m = run.evaluate(SYSTEM, tracking=True)
            log = logs[label]
            log["ms"] += [i["solve_ms"] for i in run.infos]
            log["its"] += [i["iterations"] for i in run.infos]
            log["predicted"] += sum(i["predicted_iterations"] for i in run.infos)
            log["fallbacks"] += sum(i["fallbacks"] for i in run.infos)
            log["rmse"].append(m["tracking_rms_error"])
            log["worst"].append(float(np.max(np.linalg.norm(run.X[:, :3] - run.Xref[:, :3], axis=1))))
            first.setdefault(label, run)
        print(f"lap {lap + 1}/{laps} done", file=sys.stderr)
    results = []
    for label, p, path, _ in configs:
        log = logs[label]
        ms, its = np.array(log["ms"]), np.array(log["its"])
        results.append({"split": label, "prompt_len": p, "model": path.name if path else None,
                        "val_mse_normalized": val_mse(path) if path else None, "laps": laps,
                        "solves": int(ms.size), "tracking_rmse_m": log["rmse"], "worst_error_m": log["worst"],
                        "iterations_mean": float(its.mean()), "predicted_share": log["predicted"] / float(its.sum()),
                        "fallbacks_per_lap": log["fallbacks"] / laps,
                        "solve_ms_median": float(np.median(ms)), "solve_ms_p99": float(np.percentile(ms, 99))})
    for r in results:
        r["median_vs_exact"] = r["solve_ms_median"] / results[0]["solve_ms_median"]
    return results, first


def plot(first: dict, path: Path) -> None:
    """Left: each split's x-y path against the reference; right: its position error over time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from quattro_ros.tools.tracking_plot import draw_xy
    fig, (ax_xy, ax_err) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": (1.0, 1.2)})
    draw_xy(ax_xy, first)
    ax_xy.set_title("quadrotor figure-eight, first lap")
    for label, run in first.items():
        ax_err.semilogy(run.t, np.linalg.norm(run.X[:, :3] - run.Xref[:, :3], axis=1), lw=1.0, label=label)
    ax_err.axvline(2.0, ls=":", color="0.5")   # the RMSE counts from here on (control.metrics)
    ax_err.set_xlabel("time [s]")
    ax_err.set_ylabel("position error [m]")
    ax_err.grid(True, which="both", alpha=0.3)
    ax_err.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def spread(values, scale: float = 1.0, fmt: str = "{:.2f}") -> str:
    """One number where every lap gave the same, else the median and the range."""
    v = np.asarray(values) * scale
    if np.ptp(v) == 0:
        return fmt.format(v[0])
    return f"{fmt.format(np.median(v))} ({fmt.format(v.min())} - {fmt.format(v.max())})"


def run_suite(args) -> dict:
    laps = getattr(args, "runs", None) or 5
    T = get_system(SYSTEM).default_horizon
    splits = resolve_splits(SPLITS, models_by_prompt(SYSTEM))
    results, first = fly(configurations(splits, mpc_settings.base_keywords(SYSTEM, args, OWNED)), laps)
    png = Path(args.out_dir) / FIGURE
    png.parent.mkdir(parents=True, exist_ok=True)
    plot(first, png)
    substituted = [f"{split_label(T, p)} has no model: the nearest prompt length with one, {used}, stands in"
                   for p, used, _ in splits if used != p]
    rows = [(r["split"], "-" if r["val_mse_normalized"] is None else f"{r['val_mse_normalized']:.3g}",
             spread(r["tracking_rmse_m"], 1e3), spread(r["worst_error_m"], 1e3),
             f"{r['iterations_mean']:.2f}", f"{100 * r['predicted_share']:.0f} %", f"{r['fallbacks_per_lap']:g}",
             f"{r['solve_ms_median']:.3f} / {r['solve_ms_p99']:.3f}", f"{r['median_vs_exact']:.2f}x")
            for r in results]
    period = get_system(SYSTEM).control_period
    solves = results[0]["solves"] // laps
    body = (f"## Figure-eight tracking per iLQR / TF split\n\n`quattro bench tracking --runs {laps}"
            f"{mpc_settings.parameter_text(args)}`: the quadrotor "
            f"flies one lap of the figure-eight reference ({solves * period:g} s, {solves} solves, one per "
            f"{1e3 * period:g} ms period) from hover at its centre in MuJoCo, analytic derivatives, torch backend; "
            f"iLQR(p)+TF({T}-p) solves the last p steps' gains exactly and the transformer of prompt length p "
            f"predicts the rest. The configurations take turns lap by lap, {laps} laps each. Errors: one number "
            "where every lap gave the same, else the median (min - max); RMSE of the position from t = 2 s on "
            "(`control.metrics`). Predicted iterations: the share of iterations the transformer's gains carried; "
            "fallbacks: iterations per lap where a predicted step was refused and an exact one ran instead.\n\n"
            + "".join(f"{s}.\n\n" for s in substituted)
            + f"![figure-eight per split]({png})\n\n"
            + table(["split and model", "model's val MSE (normalized gains)", "tracking RMSE [mm]",
                     "worst position error [mm]", "iters/solve", "predicted iterations", "fallbacks per lap",
                     "solve ms per period median / p99", "median vs exact's"], rows)
            + "\n\nWith analytic derivatives an exact linearization costs little next to a transformer call; "
            "where iLQR-TF gains, see the crossover in the iLQR-TF section.")
    return {"results": {"splits": [[p, used, [m.name for m in paths]] for p, used, paths in splits],
                        "configurations": results}, "markdown": body}
