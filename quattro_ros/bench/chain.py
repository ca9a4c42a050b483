"""``quattro bench chain --links 2 4 8 12 16``: where learned gains start to pay, on a family of robots of
growing size (``sim_bridge.chain_mjcf``: an n-link hanging chain, ``nq = nv = nu = n``).

MuJoCo's forward differences cost ``2 nv + nu`` perturbed steps per plan step, so exact iLQR's
linearization grows at least as ``nv^2`` per iteration while iLQR-TF linearizes only its prompt's
steps and pays one inference instead of most of the backward pass. For each n the suite takes the task
``robots/chain_<n>.yaml`` (written by the generator when missing), the model ``models/chain_<n>``
trained for it (when missing, or trained for another task, or with ``--retrain``: ``quattro collect``
then ``quattro train`` with a small budget, ``--collect-starts`` and ``--train-minutes``), and runs the
robots suite's closed loops (``bench.robots``): exact iLQR with the task's settings (a full
linearization every iteration), exact iLQR with chord steps and iLQR-TF, from the same held-out
starts (``--starts``, default 4), taking turns start by start. Reported per n: time per iteration
and its phases, closed-loop cost, and the figure ``docs/bench/chain_per_iteration.png`` (time per
iteration against nv). ``--params-file`` and ``-p`` set mpc_node's settings of the closed loops over the
task's (``bench/mpc_settings.py``); the solvers and the models are the bench's."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from quattro_ros.bench import mpc_settings, robots
from quattro_ros.bench.benchmarks_md import stamp_end, stamp_start
from quattro_ros.markdown import table
from quattro_ros.bench.robots import closed_loops, configurations, held_out_starts

LINKS = (2, 4, 8, 12, 16)
FIGURE = Path("docs/bench/chain_per_iteration.png")
# The data set and the network: the double pendulum's shape (models/double_pendulum), one torch
# thread (two threads on the shared two cores train several times slower than one).
COLLECT_STARTS = 30
TRAIN_MINUTES = 3.0
TRAIN_FLAGS = ("--d-model", "64", "--nhead", "4", "--ff", "128", "--layers", "2", "--dropout", "0.0",
               "--epochs", "200", "--patience", "15", "--lr", "2e-3", "--batch-size", "128",
               "--warmup-steps", "20", "--threads", "1", "--seed", "0", "--no-progress")
PHASES = ("linearize", "backward", "predict", "forward")

# mpc_node's parameters the bench sets itself, and how
OWNED = {**robots.OWNED, "model_path": "models/chain_<n>, trained for the chain"}

def chain_task(n: int) -> Path:
    """``robots/chain_<n>.yaml``, written (with its MJCF) by the generator when missing; relative to the
    working directory when inside it (the model cards record it as given)."""
    from quattro_ros.paths import data_dir, shown_path
    from sim_bridge.chain_mjcf import write_chain
    robots = data_dir("robots")
    task = robots / f"chain_{n}.yaml"
    return Path(shown_path(task if task.is_file() else write_chain(n, robots)))


def trained_for(path: Path, system) -> bool:
    """Whether ``path`` holds a model card for ``system``'s task as it stands."""
    card = path / "model_card.json"
    return card.is_file() and json.loads(card.read_text()).get("task_fingerprint") == system.fingerprint


def train_model(n: int, task: Path, out: Path, cache: Path, starts: int, minutes: float) -> None:
    """``quattro collect`` (``starts`` starts about the hanging pose, every hinge within the goal's angle of
    it) into ``cache``, then ``quattro train`` for ``minutes`` into ``out``."""
    from sim_bridge.chain_mjcf import ARC

    def quattro(argv):          # the user's commands, as processes (the CLI is the floor above the benches)
        return subprocess.run([sys.executable, "-m", "quattro_ros.cli", *argv]).returncode
    data = cache / f"chain_{n}.npz"
    if quattro(["collect", "--system", str(task), "--out", str(data), "--starts", str(starts),
                "--position-range", f"{ARC / n:.6g}", "--seed", "0"]):
        raise SystemExit(f"quattro bench chain: collecting chain_{n}'s data failed")
    if quattro(["train", "--system", str(task), "--data", str(data), "--out", str(out),
                "--time-limit-min", f"{minutes:g}", *TRAIN_FLAGS]):
        raise SystemExit(f"quattro bench chain: training chain_{n}'s model failed")


def crossover(results: list, solver: str, against: str):
    """The smallest nv from which ``solver``'s time per iteration stays below ``against``'s (None: never)."""
    found = None
    for e in reversed(results):
        ms = {c["config"]: c["per_iteration_ms"] for c in e["configs"]}
        if ms[solver] >= ms[against]:
            break
        found = e["nq_nv_nu"][1]
    return found


def plot(results: list, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nv = [e["nq_nv_nu"][1] for e in results]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for i, label in enumerate(c["config"] for c in results[0]["configs"]):
        rows = [next(c for c in e["configs"] if c["config"] == label) for e in results]
        color = f"C{i}"
        ax.plot(nv, [c["per_iteration_ms"] for c in rows], "o-", color=color, label=f"{label}: all phases")
        ax.plot(nv, [c["phase_ms_per_iteration"]["linearize"] for c in rows], "--", color=color, alpha=0.6,
                label=f"{label}: linearization")
    ax.set_xlabel("nv (= nu = links)")
    ax.set_ylabel("ms per iteration")
    ax.set_xticks(nv)
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title("n-link chain, closed loop: time per iLQR iteration")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_suite(args) -> dict:
    from quattro_ros.assembly.factory import default_model_path, resolve_system
    from quattro_ros.paths import shown_path

    links = args.links or list(LINKS)
    starts_per_n = args.starts or 4
    cache = Path(".cache/chain")        # the data sets (git ignores .cache/); the models go to models/
    results = []
    for n in links:
        task = chain_task(n)
        system = resolve_system(task)
        model = Path(shown_path(default_model_path(system.name)))
        trained = args.retrain or not trained_for(model, system)
        if trained:
            train_model(n, task, model, cache, args.collect_starts, args.train_minutes)
        card = json.loads((model / "model_card.json").read_text())
        stamp = stamp_start(n)      # the closed loops' time and load: the shared cores' speed drifts
        configs = [(label, solver, {**settings, "model_path": str(model)} if solver == "ilqr_tf" else settings)
                   for label, solver, settings in configurations(system, True)]
        results.append({"n": n, "task": str(task), "system": system.name,
                        "nq_nv_nu": [int(system.origin.size), system.n // 2, system.m],
                        "horizon": system.default_horizon, "trained_now": trained,
                        "model": {"samples": card["data"]["samples"], "val_mse": card["metrics"]["val_mse_normalized"],
                                  "training_s": card["training_time_s"],
                                  "parameters": card["architecture"]["num_parameters"]},
                        "configs": closed_loops(system, held_out_starts(system, starts_per_n, args.seed), configs,
                                                mpc_settings.base_keywords(str(task), args, OWNED))})
        results[-1]["stamp"] = stamp_end(stamp)
        print(f"chain_{n} done", file=sys.stderr)
    if not args.no_markdown:
        plot(results, FIGURE)
    rows = []
    for e in results:
        exact = e["configs"][0]
        for c in e["configs"]:
            p = c["phase_ms_per_iteration"]
            rows.append((e["n"], "/".join(map(str, e["nq_nv_nu"])), c["config"], f"{c['successes']}/{c['starts']}",
                         f"{c['per_iteration_ms']:.2f}", " / ".join(f"{p[k]:.2f}" for k in PHASES),
                         f"{c['iterations_mean']:.2f}", f"{c['solve_ms_p50']:.2f} / {c['solve_ms_p99']:.2f}",
                         f"{c['solve_ms_total'] / exact['solve_ms_total']:.2f}x",
                         f"{c['cost_total']:.4g} ({c['cost_total'] / exact['cost_total'] - 1:+.2%})", c["fallbacks"],
                         f"{e['stamp']['utc_start'][11:16]}, {e['stamp']['load_start']} / {e['stamp']['load_end']}"))
    models = [(e["n"], e["model"]["parameters"], e["model"]["samples"], f"{e['model']['training_s'] / 60:.1f}",
               f"{e['model']['val_mse']:.3g}") for e in results]
    wins = {against: crossover(results, "iLQR-TF", against) for against in ("exact iLQR", "exact iLQR, chord steps")}
    verdict = "; ".join(f"against {against}: faster from nv = {nv} on" if nv is not None else
                        f"against {against}: not faster at the largest, nv = {results[-1]['nq_nv_nu'][1]}"
                        for against, nv in wins.items())
    body = (f"## Where learned gains pay: the n-link chain\n\n`quattro bench chain --links {' '.join(map(str, links))} "
            f"--starts {starts_per_n} --seed {args.seed}{mpc_settings.parameter_text(args)}`: the chains of "
            "`sim_bridge/chain_mjcf.py` "
            "(`robots/chain_<n>.yaml`, nq = nv = nu = n), each task's closed loop (its `duration`) from held-out "
            "starts, the three solvers taking turns start by start; iLQR-TF with `models/chain_<n>`, trained for "
            "that n (table below). Time per iteration is all solve time over all iterations; its phases: "
            "linearization (MuJoCo's forward differences), backward pass, inference, rollouts (the line search's "
            "forward passes). Total and cost are against exact iLQR on the same starts.\n\n"
            f"![time per iteration against nv]({FIGURE.as_posix()})\n\n"
            + table(["links", "nq/nv/nu", "solver", "success", "ms/iter",
                     "linearize / backward / inference / rollouts ms", "iters/solve", "solve p50 / p99 ms",
                     "total vs exact", "closed-loop cost (vs exact)", "fallbacks",
                     "UTC, load start / end"], rows)
            + f"\n\niLQR-TF's time per iteration {verdict}.\n\nThe models (`quattro collect` then `quattro train`, "
            "as `bench/chain.py` runs them):\n\n"
            + table(["links", "parameters", "samples", "training min", "val MSE (normalized)"], models))
    return {"results": results, "markdown": body}
