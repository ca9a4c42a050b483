"""``quattro sweep``: train and measure a grid of gain transformers, one job per grid cell.

The grid is every combination of ``--d-models`` x ``--nheads`` x ``--prompt-lens``:

- ``--grid ablation`` (the paper's ablation figure): d_model {32, 64, 128, 256}
  x nhead {1, 2, 4, 8} at the system's prompt length;
- ``--grid prompt``: prompt lengths at d_model 64, 4 heads (models/sweep/ holds
  hand-trained models of that width with 2 layers, ff 128: ``--layers 2 --ff 128``).

Each cell trains with the same budget (``--steps`` optimizer steps of
``--batch-size`` on ``--max-samples`` samples, no early stop) and the same seed,
through ``learning.train``, then measures where it ran: the validation MSE
(normalized gains, held-out starts) and the paper's control MSE, one iLQR-TF
iteration against one exact iteration from the same warm start at the states of
a recorded closed-loop run (``evaluation.control_mse``). A cell hands its
checkpoint back as bytes, so on a cluster they all land here; batch-1 inference
latency (torch, and onnxruntime where the export works) is then measured here,
after the grid, every cell in turns on this one machine, where the cells'
training no longer competes for the cores. ``--data`` must be readable at the
same path wherever the cells run (shared storage on a multi-machine cluster).

Writes ``sweep.json`` (every number and the options), ``sweep.md`` (the table)
and ``sweep.png`` (heat maps over d_model x nhead, or curves over the prompt
length) in ``--out-dir``, the checkpoints under ``<out-dir>/cells/``.
"""
from __future__ import annotations

import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from quattro_ros.learning.dataset import DatasetError
from quattro_ros.systems import SYSTEMS, InputError, get_system
from quattro_ros.tools.executors import ExecutorError, make_executor
from quattro_ros.tools.executors import add_arguments as add_executor_arguments

GRIDS = {
    "ablation": {"d_models": [32, 64, 128, 256], "nheads": [1, 2, 4, 8], "prompt_lens": None},
    "prompt": {"d_models": [64], "nheads": [4], "prompt_lens": {"cartpole": [1, 5, 10, 15, 20, 25],
                                                                "quadrotor": [1, 5, 10, 20, 30, 40]}},
}
CELL_FILES = ("model.safetensors", "model_card.json", "loss_curve.png", "train.log")
LATENCY_ROUNDS = 5   # latency in turns over the cells, so that a drifting machine weighs on all alike


class CellError(RuntimeError):
    """A cell's training refused to run (train stops with SystemExit)."""


def int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise InputError(f"expected comma-separated integers, got {text!r}") from exc
    if not values or min(values) < 1:
        raise InputError(f"expected positive integers, got {text!r}")
    return values


def configure(p) -> None:
    p.add_argument("--system", choices=SYSTEMS, required=True)
    p.add_argument("--data", required=True, help="collector output (.npz with its .json sidecar)")
    p.add_argument("--grid", choices=sorted(GRIDS), default="ablation",
                   help="ablation: d_model x nhead; prompt: prompt lengths (the lists below override either)")
    p.add_argument("--d-models", default=None, help="comma-separated d_model values")
    p.add_argument("--nheads", default=None, help="comma-separated nhead values (each must divide every d_model)")
    p.add_argument("--prompt-lens", default=None, help="comma-separated prompt lengths (default: the grid's)")
    p.add_argument("--layers", type=int, default=3)
    p.add_argument("--ff", type=int, default=None, help="feed-forward width (default: the system's, as train)")
    p.add_argument("--steps", type=int, default=1000, help="optimizer steps per cell: the training budget")
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--max-samples", type=int, default=20000, help="samples drawn from --data (seeded)")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--warmup-steps", type=int, default=None, help="default: a tenth of --steps, at most 200")
    p.add_argument("--val-fraction", type=float, default=0.1)
    p.add_argument("--seed", type=int, default=0, help="every cell's seed (data subset, split, initial weights)")
    p.add_argument("--threads", type=int, default=1, help="torch threads per cell (CPUs per Ray task)")
    p.add_argument("--solves", type=int, default=100, help="recorded states for the control MSE")
    p.add_argument("--latency-calls", type=int, default=200, help="batch-1 calls timed per cell and backend")
    p.add_argument("--backends", default="torch,onnxruntime", help="inference backends timed")
    p.add_argument("--out-dir", default=None, help="default: runs/sweep/<system>_<grid>")
    add_executor_arguments(p, default_workers=1)


def grid_cells(system_name: str, grid: str, d_models=None, nheads=None, prompt_lens=None) -> list[dict]:
    """The grid's cells as dicts of d_model, nhead, prompt_len; InputError on a cell that cannot be built."""
    system = get_system(system_name)
    spec = GRIDS[grid]
    d_models = d_models or spec["d_models"]
    nheads = nheads or spec["nheads"]
    prompt_lens = prompt_lens or (spec["prompt_lens"] or {}).get(system.name) or [system.default_prompt_len]
    bad = [f"{d} by {h}" for d in d_models for h in nheads if d % h]
    if bad:
        raise InputError(f"d_model must be divisible by nhead; not: {', '.join(bad)}")
    T = system.default_horizon
    if max(prompt_lens) >= T:
        raise InputError(f"prompt lengths must be below the horizon ({T}), got {max(prompt_lens)}")
    return [{"d_model": d, "nhead": h, "prompt_len": p} for p in prompt_lens for d in d_models for h in nheads]


def cell_name(cell: dict) -> str:
    return f"d{cell['d_model']}_h{cell['nhead']}_p{cell['prompt_len']}"


def run_cell(job: dict) -> dict:
    """Worker: train one cell in a scratch folder, measure its accuracy; metrics and the checkpoint's bytes."""
    from quattro_ros.evaluation.control_mse import control_mse
    from quattro_ros.learning.train import TrainConfig, train

    scratch = Path(tempfile.mkdtemp(prefix=f"quattro_sweep_{cell_name(job['cell'])}_"))
    try:
        config = TrainConfig(out=scratch, **job["train"])
        with open(scratch / "train.log", "w") as log:
            try:
                summary = train(config, log=lambda line: print(line, file=log, flush=True))
            except SystemExit as exc:  # a pool worker that exits loses its job, and the pool waits for it
                raise CellError(f"cell {cell_name(job['cell'])}: {exc}") from None
        accuracy = control_mse(config.system, scratch, job["xs"], job["ts"])
        card = json.loads((scratch / "model_card.json").read_text())
        files = {name: (scratch / name).read_bytes() for name in CELL_FILES if (scratch / name).is_file()}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return {**job["cell"], "name": cell_name(job['cell']), "num_parameters": card["architecture"]["num_parameters"],
            "val_mse_normalized": summary["metrics"].get("val_mse_normalized"),
            "val_mse_raw": summary["metrics"].get("val_mse_raw"), "best_epoch": summary["best_epoch"],
            "steps": summary["steps"], "stop_reason": summary["stop_reason"],
            "training_time_s": summary["training_time_s"],
            **{k: accuracy[k] for k in ("u_mse_median", "u_mse_p10", "u_mse_p90", "u_mse_mean", "gain_mse_median")},
            "host": platform.node(), "files": files}


def measure_latencies(system_name: str, cells: list[dict], backends, calls: int) -> None:
    """Batch-1 latency per cell and backend, in ``LATENCY_ROUNDS`` turns over the cells; into each cell's dict."""
    from quattro_ros.assembly.factory import make_predictor
    from quattro_ros.evaluation.latency import measure_latency
    from quattro_ros.control import SolverSettings

    system = get_system(system_name)
    predictors = {}
    for cell in cells:
        cell["latency"] = {}
        settings = SolverSettings(horizon=system.default_horizon, prompt_len=cell["prompt_len"])
        for backend in backends:
            try:
                predictors[cell["name"], backend] = make_predictor(system, settings, backend, cell["path"])
            except Exception as exc:  # a backend that cannot run here is reported, not hidden
                cell["latency"][backend] = {"error": str(exc)}
    times = {key: [] for key in predictors}
    per_round = max(1, calls // LATENCY_ROUNDS)
    for _ in range(LATENCY_ROUNDS):
        for key, predictor in predictors.items():
            times[key].append(measure_latency(predictor, n_calls=per_round, keep_times=True)["times_ms"])
    for (name, backend), predictor in predictors.items():
        ms = np.concatenate(times[name, backend])
        cell = next(c for c in cells if c["name"] == name)
        cell["latency"][backend] = {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)),
                                    "calls": int(ms.size)}
        predictor.close()


def run(args) -> int:
    try:
        return _run(args)
    except (InputError, ExecutorError, DatasetError, CellError) as exc:
        print(f"quattro sweep: {exc}", file=sys.stderr)
        return 2


def _run(args) -> int:
    from tqdm import tqdm

    from quattro_ros.evaluation.recorded_run import record_states
    from quattro_ros.learning.dataset import read_sidecar
    from quattro_ros.learning.train import SYSTEM_DEFAULTS

    cells = grid_cells(args.system, args.grid, args.d_models and int_list(args.d_models),
                       args.nheads and int_list(args.nheads), args.prompt_lens and int_list(args.prompt_lens))
    if args.steps < 1 or args.batch_size < 1 or args.max_samples < 1 or args.solves < 1 or args.threads < 1:
        raise InputError("--steps, --batch-size, --max-samples, --solves and --threads must be >= 1")
    if not Path(args.data).is_file():
        raise InputError(f"--data {args.data}: no such file (collect one with `quattro collect`)")
    side, horizon = read_sidecar(args.data), get_system(args.system).default_horizon
    if side.get("system") != args.system or side.get("horizon") != horizon:
        raise InputError(f"--data {args.data} holds {side.get('system')} data of horizon {side.get('horizon')}; "
                         f"the sweep needs {args.system} data of horizon {horizon} (the MPC's)")
    backends = [b for b in args.backends.split(",") if b]
    out_dir = Path(args.out_dir or Path("runs") / "sweep" / f"{args.system}_{args.grid}")
    warmup = args.warmup_steps if args.warmup_steps is not None else min(200, args.steps // 10)
    ff = args.ff or SYSTEM_DEFAULTS[args.system]["ff"]
    # The executor first: a bad --address or a missing Ray stops the run before any work.
    with make_executor(args.executor, args.workers, args.address, cpus_per_job=args.threads) as executor:
        where = executor.describe()
        xs, ts = record_states(args.system, args.solves)
        # An epoch has at least one step, so neither epochs nor patience ends a cell before its --steps steps.
        jobs = [{"cell": cell, "xs": xs, "ts": ts,
                 "train": dict(system=args.system, data=str(Path(args.data).resolve()),
                               prompt_len=cell["prompt_len"], d_model=cell["d_model"], nhead=cell["nhead"], ff=ff,
                               layers=args.layers, epochs=args.steps, max_steps=args.steps, patience=args.steps,
                               batch_size=args.batch_size, lr=args.lr, warmup_steps=warmup,
                               val_fraction=args.val_fraction, max_samples=args.max_samples, seed=args.seed,
                               threads=args.threads, no_progress=True,
                               command_line=f"quattro sweep cell {cell_name(cell)}")}
                for cell in cells]
        load_before = os.getloadavg()
        t0 = time.time()
        results = []
        for result in tqdm(executor.imap(run_cell, jobs), total=len(jobs), desc=f"sweep {args.system}",
                           file=sys.stderr, mininterval=2.0):
            path = out_dir / "cells" / result["name"]
            path.mkdir(parents=True, exist_ok=True)
            for name, blob in result.pop("files").items():
                (path / name).write_bytes(blob)
            result["path"] = str(path)
            results.append(result)
        grid_s = time.time() - t0
    load_after_grid = os.getloadavg()
    measure_latencies(args.system, results, backends, args.latency_calls)
    report = {
        "system": args.system, "grid": args.grid, "cells": results, "executor": where,
        "budget": {"steps": args.steps, "batch_size": args.batch_size, "max_samples": args.max_samples,
                   "lr": args.lr, "warmup_steps": warmup, "layers": args.layers, "ff": ff, "seed": args.seed,
                   "threads": args.threads, "val_fraction": args.val_fraction},
        "data": str(args.data), "solves": args.solves, "latency_backends": backends,
        "grid_wall_s": round(grid_s, 1), "machine": {"cpus": os.cpu_count(), "processor": platform.processor(),
                                                     "load_before": load_before, "load_after_grid": load_after_grid,
                                                     "load_after_latency": os.getloadavg()},
        "command": "quattro sweep " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["sweep"] else " ".join(sys.argv),
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "sweep.json").write_text(json.dumps(report, indent=2))
    (out_dir / "sweep.md").write_text(markdown(report))
    plot(report, out_dir / "sweep.png")
    print(markdown(report))
    print(f"wrote {out_dir / 'sweep.json'}, {out_dir / 'sweep.md'}, {out_dir / 'sweep.png'}")
    return 0


def _latency_text(cell: dict, backend: str) -> str:
    r = cell["latency"].get(backend, {})
    return f"{r['median_ms']:.3f} / {r['p99_ms']:.3f}" if "median_ms" in r else "-"


def markdown(report: dict) -> str:
    from quattro_ros.markdown import table

    b, m = report["budget"], report["machine"]
    head = (f"`{report['command']}`: {report['system']}, {len(report['cells'])} cells, each {b['steps']} steps of "
            f"batch {b['batch_size']} on {b['max_samples']} samples ({b['layers']} layers, ff {b['ff']}, seed "
            f"{b['seed']}, {b['threads']} thread(s)); executor {report['executor']['executor']}; grid "
            f"{report['grid_wall_s']} s; {m['cpus']} CPUs, load average {m['load_before'][0]:.2f} before, "
            f"{m['load_after_grid'][0]:.2f} after the grid. Control MSE: one iLQR-TF against one exact iteration "
            f"over {report['solves']} recorded states (N^2). Latency: batch 1, 1 thread, median / p99 ms.\n\n")
    backends = report["latency_backends"]
    rows = [(c["d_model"], c["nhead"], c["prompt_len"], f"{c['num_parameters']:,}",
             f"{c['val_mse_normalized']:.4g}", f"{c['u_mse_median']:.3g} ({c['u_mse_p10']:.2g}-{c['u_mse_p90']:.2g})",
             *[_latency_text(c, be) for be in backends], f"{c['training_time_s']:.0f}") for c in report["cells"]]
    return head + table(["d_model", "nhead", "prompt", "parameters", "val MSE (normalized)",
                         "control MSE median (p10-p90)", *[f"{be} ms" for be in backends], "train s"], rows) + "\n"


def plot(report: dict, path: Path) -> None:
    """Heat maps over d_model x nhead (a row per prompt length), or curves when only the prompt length varies."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = report["cells"]
    ds = sorted({c["d_model"] for c in cells})
    hs = sorted({c["nhead"] for c in cells})
    ps = sorted({c["prompt_len"] for c in cells})
    metrics = [("val_mse_normalized", "val MSE (normalized)", True), ("u_mse_median", "control MSE [N^2]", True)]
    metrics += [(("latency", be), f"{be} latency [ms]", False) for be in report["latency_backends"]]

    def value(c, key):
        if isinstance(key, tuple):
            return c["latency"].get(key[1], {}).get("median_ms", np.nan)
        return c[key]

    if len(ds) == 1 and len(hs) == 1:
        fig, axes = plt.subplots(1, len(metrics), figsize=(3.6 * len(metrics), 3.2), squeeze=False)
        for ax, (key, label, log) in zip(axes[0], metrics):
            sel = sorted(cells, key=lambda c: c["prompt_len"])
            ax.plot([c["prompt_len"] for c in sel], [value(c, key) for c in sel], "o-")
            ax.set_xlabel("prompt length")
            ax.set_title(label, fontsize=9)
            if log:
                ax.set_yscale("log")
            ax.grid(True, alpha=0.3)
    else:
        fig, axes = plt.subplots(len(ps), len(metrics), figsize=(3.6 * len(metrics), 3.2 * len(ps)), squeeze=False)
        for row, p in zip(axes, ps):
            for ax, (key, label, log) in zip(row, metrics):
                grid = np.full((len(ds), len(hs)), np.nan)
                for c in cells:
                    if c["prompt_len"] == p:
                        grid[ds.index(c["d_model"]), hs.index(c["nhead"])] = value(c, key)
                shown = np.log10(np.where(grid > 0, grid, np.nan)) if log else grid
                im = ax.imshow(shown, cmap="viridis_r", aspect="auto")
                for i in range(len(ds)):
                    for j in range(len(hs)):
                        if np.isfinite(grid[i, j]):
                            dark = im.norm(shown[i, j]) > 0.5   # viridis_r: high values are dark
                            ax.text(j, i, f"{grid[i, j]:.3g}", ha="center", va="center", fontsize=7,
                                    color="w" if dark else "k")
                ax.set_xticks(range(len(hs)), hs)
                ax.set_yticks(range(len(ds)), ds)
                ax.set_xlabel("nhead")
                ax.set_ylabel("d_model")
                ax.set_title(f"{label}{' (log10 colour)' if log else ''}, p={p}", fontsize=8)
                bar = fig.colorbar(im, ax=ax, fraction=0.046)
                bar.formatter.set_useOffset(False)   # an offset label would sit on the title
                bar.update_ticks()
    fig.suptitle(f"quattro sweep: {report['system']}, {report['budget']['steps']} steps per cell", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
