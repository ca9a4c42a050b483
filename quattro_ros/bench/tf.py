"""``quattro bench tf``: iLQR-TF against exact iLQR, measured side by side.

- accuracy: validation MSE of normalized gains (from each model card), and the
  paper's metric: the MSE between the input sequence after one iLQR-TF
  iteration and after one exact iteration (both at step size 1, predicted gains
  used as they are, no safety net), from the same warm start at every state of
  a recorded closed-loop run; plus the raw gain MSE;
- latency: batch-1 inference per backend and model (median, p99);
- closed loop: iLQR-TF vs exact iLQR from the cart-pole grid and held-out
  quadrotor starts: success, iterations per MPC call, closed-loop cost, each
  ratio over all starts and at the start where it is worst (named);
- prompt-length sweep (models under models/sweep/): time per iteration and
  control MSE per iLQR/TF split, as the paper's bar-and-scatter figure.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from quattro_ros.control import SolverSettings
from quattro_ros.paths import models_dir
from quattro_ros.systems import get_system
from quattro_ros.bench.suites import replay
from quattro_ros.evaluation.control_mse import control_mse
from quattro_ros.evaluation.recorded_run import record_states
from quattro_ros.markdown import table
from quattro_ros.assembly.factory import make_mpc, make_predictor


def shipped_models(system_name: str):
    return [p for p in sorted(models_dir().glob(f"{system_name}*")) if (p / "model_card.json").is_file()]


def latency(system_name: str, model_path, backends, calls: int) -> list:
    from quattro_ros.evaluation.latency import measure_latency
    system = get_system(system_name)
    card = json.loads((Path(model_path) / "model_card.json").read_text())
    settings = SolverSettings(horizon=int(card["horizon"]), prompt_len=int(card["prompt_len"]))
    out = []
    for b in backends:
        try:
            pred = make_predictor(system, settings, b, model_path)
        except Exception as exc:  # report, do not hide, a backend that cannot run here
            out.append({"backend": b, "error": str(exc)})
            continue
        r = measure_latency(pred, n_calls=calls)
        out.append({"backend": b, "median_ms": r["median_ms"], "p99_ms": r["p99_ms"]})
    return out


# Seconds per closed-loop run of the acceptance sets (the cart-pole's 5 s limit; 6 s for the quadrotor so
# that its last-second steady-state window follows the 5 s settling limit).
CLOSED_LOOP_S = {"cartpole": 5.0, "quadrotor": 6.0}


def closed_loop_starts(system_name: str, seed: int, count: int = 0) -> np.ndarray:
    """The acceptance starts: the cart-pole grid or the held-out quadrotor LHS (seed); ``count`` > 0 draws a subset."""
    from quattro_ros.tools.collect import cartpole_grid_starts, quadrotor_lhs_starts
    starts = cartpole_grid_starts() if system_name == "cartpole" else quadrotor_lhs_starts(100, seed=seed)
    if count:
        starts = starts[np.random.default_rng(0).choice(len(starts), min(count, len(starts)), replace=False)]
    return starts


def closed_loop(system_name: str, model_path, backend: str, starts, duration: float,
                solvers=("ilqr", "ilqr_tf"), backend_options=None, on_run=None) -> dict:
    """Exact iLQR and iLQR-TF from the same starts in MuJoCo: success, iterations, cost.

    ``on_run(solver, index, run, metrics)`` is called after every run (per-start records).
    """
    from sim_bridge.closed_loop import run_closed_loop
    from quattro_ros.control.metrics import closed_loop_cost
    from quattro_ros.control.policies import MPCPolicy
    system = get_system(system_name)
    out = {}
    for solver in solvers:
        mpc, notes = make_mpc(system, solver, model_path=model_path, backend=backend,
                              backend_options=backend_options)
        if notes:
            return {"error": notes[0]}
        mpc.warmup()
        ok, iters, costs, fallbacks, worst, compute = 0, [], [], 0, 0.0, 0.0
        for index, x0 in enumerate(starts):
            mpc.reset()
            run = run_closed_loop(system, MPCPolicy(mpc), x0, duration)
            m = run.evaluate(system_name)
            if on_run is not None:
                on_run(solver, index, run, m)
            ok += m["success"]
            worst = max(worst, m["final_state_error"])
            iters.append(np.mean([i["iterations"] for i in run.infos]))
            costs.append(closed_loop_cost(run.X, run.U, run.Xref, system.u_goal, system.cost.Q, system.cost.R))
            fallbacks += sum(i["fallbacks"] for i in run.infos)
            compute += sum(i["solve_ms"] for i in run.infos) / 1e3
        out[solver] = {"starts": len(starts), "success": int(ok), "iterations_mean": float(np.mean(iters)),
                       "cost_total": float(np.sum(costs)), "worst_final_error": worst, "fallbacks": int(fallbacks),
                       "compute_s": compute, "costs": [float(c) for c in costs],
                       "iterations": [float(i) for i in iters]}
    return with_ratios(out, starts)


def with_ratios(out: dict, starts=None) -> dict:
    """Add iLQR-TF's iteration and cost ratios to exact iLQR where ``out`` has both solvers: over all
    starts (``iteration_ratio``, ``cost_ratio``) and at the start where each ratio is largest
    (``worst_iterations``, ``worst_cost``: the start's index in the set, its ratio, the start itself when
    ``starts`` is given). A user meets one start, not the mean."""
    if "ilqr" in out and "ilqr_tf" in out:
        tf, exact = out["ilqr_tf"], out["ilqr"]
        out["iteration_ratio"] = tf["iterations_mean"] / exact["iterations_mean"]
        out["cost_ratio"] = tf["cost_total"] / exact["cost_total"]
        for key, name in (("iterations", "worst_iterations"), ("costs", "worst_cost")):
            a, b = np.asarray(tf[key]), np.asarray(exact[key])
            with np.errstate(divide="ignore", invalid="ignore"):
                ratios = np.where(a == b, 1.0, a / b)     # the goal as a start costs 0 with both
            i = int(np.argmax(ratios))
            out[name] = {"index": i, "ratio": float(ratios[i])}
            if starts is not None:
                out[name]["start"] = [float(v) for v in starts[i]]
    return out


def closed_loop_table(closed_loop: dict) -> str:
    """The closed-loop rows (``{model: closed_loop()}``, each with both solvers) and the worst starts."""
    rows, named = [], []
    for model, v in closed_loop.items():
        if "ilqr" not in v:
            continue
        tf, exact, wi, wc = v["ilqr_tf"], v["ilqr"], v["worst_iterations"], v["worst_cost"]
        rows.append((model, tf["starts"], f"{tf['success']} / {exact['success']}",
                     f"{tf['iterations_mean']:.2f} / {exact['iterations_mean']:.2f} ({v['iteration_ratio']:.2f}x)",
                     f"{wi['ratio']:.2f}x (#{wi['index']})", f"{v['cost_ratio']:.4f}",
                     f"{wc['ratio']:.4f} (#{wc['index']})", tf["fallbacks"], f"{tf['worst_final_error']:.1e}"))
        named += [f"{model} #{w['index']} = [{', '.join(f'{x:.4g}' for x in w['start'])}]"
                  for w in (wc, wi) if "start" in w]
    text = table(["model", "starts", "success TF / exact", "iters/solve TF / exact (mean ratio)",
                  "worst start's iteration ratio", "closed-loop cost ratio TF/exact (all starts)",
                  "worst start's cost ratio", "fallbacks", "worst final error TF"], rows)
    if named:
        text += "\n\nWorst starts (#index in the set = start state): " + "; ".join(dict.fromkeys(named)) + "."
    return text


def sweep(system_name: str, xs, ts, derivatives) -> list:
    rows = []
    paths = sorted((models_dir() / "sweep").glob(f"{system_name}_p*")) + [models_dir() / f"{system_name}_small"]
    for path in paths:
        if not (path / "model_card.json").is_file():
            continue
        acc = control_mse(system_name, path, xs, ts)
        arch = json.loads((path / "model_card.json").read_text())["architecture"]
        acc["architecture"] = f"d{arch['d_model']}, {arch['num_layers']} layers"
        system = get_system(system_name)
        for deriv in derivatives:
            mpc, notes = make_mpc(system, "ilqr_tf", deriv, prompt_len=acc["prompt_len"], model_path=path)
            if notes:
                continue
            r = replay(mpc, xs, ts)
            rows.append({"model": path.name, "derivatives": deriv, **acc, "per_iteration_ms": r["median_ms"]})
    return rows


def plot_sweep(rows, exact_ms: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    systems = sorted({r["system"] for r in rows})
    fig, axes = plt.subplots(len(systems), 1, figsize=(8, 3.6 * len(systems)), squeeze=False)
    for ax, name in zip(axes[:, 0], systems):
        sel = sorted([r for r in rows if r["system"] == name and r["derivatives"] == "mujoco"],
                     key=lambda r: -r["prompt_len"])
        T = get_system(name).default_horizon
        labels = [f"iLQR ({T})\nTF (0)"] + [f"iLQR ({r['prompt_len']})\nTF ({T - r['prompt_len']})" for r in sel]
        times = [exact_ms.get(name, np.nan)] + [r["per_iteration_ms"] for r in sel]
        ax.bar(range(len(times)), times, color=["0.5"] + ["tab:blue"] * len(sel))
        ax.set_xticks(range(len(times)), labels, fontsize=7)
        ax.set_ylabel("ms / iteration (MuJoCo FD)")
        ax2 = ax.twinx()
        for i, r in enumerate(sel, start=1):
            ax2.errorbar([i], [r["u_mse_median"]], yerr=[[r["u_mse_median"] - r["u_mse_p10"]],
                                                          [r["u_mse_p90"] - r["u_mse_median"]]],
                         fmt="o", color="tab:red", capsize=3)
        ax2.set_yscale("log")
        ax2.set_ylabel("control MSE vs iLQR [N^2]", color="tab:red")
        ax.set_title(name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


class SlowLinearization:
    """The analytic model with an artificial cost per linearized step (a busy wait).

    Stands in for any black-box model whose derivatives cost ``us_per_step``,
    to trace the speed-up of iLQR-TF over exact iLQR against derivative cost.
    """

    def __init__(self, model, us_per_step: float):
        self.model, self.delay = model, us_per_step * 1e-6
        self.n, self.m, self.dt = model.n, model.m, model.dt

    def __getattr__(self, name):
        return getattr(self.model, name)

    def linearize(self, X, U):
        end = time.perf_counter() + self.delay * U.shape[0]
        out = self.model.linearize(X, U)
        while time.perf_counter() < end:
            pass
        return out


def crossover(system_name: str, model_path, xs, ts, costs_us) -> list:
    """Per-iteration time of exact iLQR and iLQR-TF as the cost of one step's derivatives grows."""
    system = get_system(system_name)
    rows = []
    for c in costs_us:
        row = {"us_per_step": c}
        for solver in ("ilqr", "ilqr_tf"):
            mpc, _ = make_mpc(system, solver, model_path=model_path)
            mpc.model = SlowLinearization(mpc.model, c)
            row[solver] = replay(mpc, xs[: max(20, len(xs) // 4)], ts[: max(20, len(ts) // 4)])["median_ms"]
        row["speedup"] = row["ilqr"] / row["ilqr_tf"]
        rows.append(row)
    return rows


def provider_cost_us(system_name: str, derivatives: str) -> float:
    """Measured cost of one step's Jacobians for a real derivative provider (us)."""
    from quattro_ros.assembly import make_model
    system = get_system(system_name)
    model = make_model(system, derivatives)
    T = system.default_horizon
    X = np.tile(system.x_goal, (T, 1)) + 0.01
    U = np.tile(system.u_goal, (T, 1))
    model.linearize(X, U)
    t0 = time.perf_counter()
    for _ in range(5):
        model.linearize(X, U)
    return (time.perf_counter() - t0) / 5 / T * 1e6


def plot_crossover(curves: dict, markers: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, rows in curves.items():
        c = [r["us_per_step"] for r in rows]
        ax.plot(c, [r["speedup"] for r in rows], "o-", label=f"{name} ({rows[0]['model']})")
        for label, us in markers.get(name, {}).items():
            ax.axvline(us, ls=":", color="0.6")
            ax.text(us, ax.get_ylim()[1] if ax.get_ylim()[1] > 1 else 1, f" {name} {label}", rotation=90,
                    va="top", fontsize=7)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xscale("symlog", linthresh=1.0)
    ax.set_xlabel("cost of one step's derivatives [us]")
    ax.set_ylabel("per-iteration speed-up, iLQR-TF / exact")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_suite(args) -> dict:
    out = {"accuracy": [], "latency": [], "closed_loop": {}, "sweep": []}
    md = ["## iLQR-TF\n", f"`quattro bench tf --solves {args.solves}` (closed-loop starts: cart-pole grid, "
          f"quadrotor Latin hypercube seed {args.seed}, not used in training).\n"]
    exact_ms = {}
    for name in args.systems:
        xs, ts = record_states(name, args.solves)
        models = shipped_models(name)
        for path in models:
            acc = control_mse(name, path, xs, ts)
            acc.update(system=name, model=path.name)
            out["accuracy"].append(acc)
            for lat in latency(name, path, args.backends, 300):
                out["latency"].append({"system": name, "model": path.name, **lat})
            print(acc, file=sys.stderr)
        if models and not args.skip_closed_loop:
            starts = closed_loop_starts(name, args.seed, args.starts)
            exact_run = closed_loop(name, None, "torch", starts, CLOSED_LOOP_S[name], solvers=("ilqr",))
            for path in models:           # every shipped model against the same exact runs
                tf_run = closed_loop(name, path, "torch", starts, CLOSED_LOOP_S[name], solvers=("ilqr_tf",))
                res = out["closed_loop"][path.name] = with_ratios({**exact_run, **tf_run}, starts)
                print(f"{path.name}: cost ratio {res['cost_ratio']:.4f} (worst {res['worst_cost']['ratio']:.4f}, "
                      f"start #{res['worst_cost']['index']}), iteration ratio {res['iteration_ratio']:.3f} (worst "
                      f"{res['worst_iterations']['ratio']:.3f}, start #{res['worst_iterations']['index']})",
                      file=sys.stderr)
        exact, _ = make_mpc(get_system(name), "ilqr", "mujoco")
        exact_ms[name] = replay(exact, xs, ts)["median_ms"]
        for row in sweep(name, xs, ts, ["mujoco", "analytic"]):
            out["sweep"].append({"system": name, **row})
        if models:
            fast = min(models, key=lambda p: json.loads((p / "model_card.json").read_text())["architecture"][
                "num_parameters"])
            rows = crossover(name, fast, xs, ts, [0, 3, 10, 30, 100, 300, 1000])
            for r in rows:
                r["model"] = fast.name
            out.setdefault("crossover", {})[name] = rows
            out.setdefault("provider_us", {})[name] = {d: provider_cost_us(name, d) for d in
                                                       ("analytic", "mujoco", "fd")}
    md.append("### Accuracy\n\nControl MSE: one iteration from the same warm start, iLQR-TF vs exact iLQR "
              "(N^2; median and p10-p90 over the recorded states).\n")
    md.append(table(["system", "model", "prompt", "val MSE (normalized gains)", "control MSE median",
                     "p10 - p90", "gain MSE median"],
                    [(a["system"], a["model"], a["prompt_len"], f"{a['val_mse_normalized']:.4g}"
                      if a["val_mse_normalized"] is not None else "-", f"{a['u_mse_median']:.3g}",
                      f"{a['u_mse_p10']:.3g} - {a['u_mse_p90']:.3g}", f"{a['gain_mse_median']:.3g}")
                     for a in out["accuracy"]]))
    md.append("\n### Inference latency (batch 1, 1 thread)\n")
    md.append(table(["system", "model", "backend", "median ms", "p99 ms"],
                    [(r["system"], r["model"], r["backend"], f"{r['median_ms']:.3f}" if "median_ms" in r else
                      r.get("error", "-"), f"{r['p99_ms']:.3f}" if "p99_ms" in r else "-") for r in out["latency"]]))
    if out["closed_loop"]:
        md.append("\n### Closed loop: iLQR-TF against exact iLQR from the same starts (MuJoCo, torch backend)\n")
        md.append(closed_loop_table(out["closed_loop"]))
    if out["sweep"]:
        png = Path(args.out_dir) / "tf_prompt_sweep.png"
        png.parent.mkdir(parents=True, exist_ok=True)
        plot_sweep(out["sweep"], exact_ms, png)
        md.append(f"\n### Prompt-length sweep (small models: models/sweep/ and models/*_small)\n\n![sweep]({png})\n")
        md.append(table(["system", "model", "architecture", "prompt", "derivatives", "ms/iter",
                         "control MSE median (p10-p90)"],
                        [(r["system"], r["model"], r.get("architecture", "-"), r["prompt_len"], r["derivatives"],
                          f"{r['per_iteration_ms']:.3f}",
                          f"{r['u_mse_median']:.3g} ({r['u_mse_p10']:.2g}-{r['u_mse_p90']:.2g})")
                         for r in out["sweep"]]))
        md.append("\nExact iLQR with MuJoCo FD, same states: " +
                  ", ".join(f"{k} {v:.3f} ms/iter" for k, v in exact_ms.items()))
    if out.get("crossover"):
        png = Path(args.out_dir) / "tf_crossover.png"
        png.parent.mkdir(parents=True, exist_ok=True)
        plot_crossover(out["crossover"], out["provider_us"], png)
        md.append("\n### Crossover: speed-up against the cost of derivatives\n\nThe analytic model with an "
                  "artificial cost per linearized step, exact iLQR vs iLQR-TF on the same recorded states "
                  f"(per-iteration medians).\n\n![crossover]({png})\n")
        md.append(table(["system", "model", "us per step"] + ["exact ms/iter", "TF ms/iter", "speed-up"],
                        [(k, r["model"], r["us_per_step"], f"{r['ilqr']:.3f}", f"{r['ilqr_tf']:.3f}",
                          f"{r['speedup']:.2f}x") for k, rows in out["crossover"].items() for r in rows]))
        md.append("\nMeasured cost of one step's derivatives: " + "; ".join(
            f"{k}: " + ", ".join(f"{d} {v:.1f} us" for d, v in prov.items()) for k, prov in out["provider_us"].items()))
    return {"results": out, "markdown": "\n".join(md)}
