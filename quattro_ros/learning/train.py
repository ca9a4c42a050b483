"""Training (``quattro train``): fit a gain transformer to collected iLQR-in-MPC data.

Adam on the MSE of normalized gain tokens, early stopping on the validation
loss (split by initial state), a progress bar, one log line per epoch, a
loss-curve PNG, and the best checkpoint with its model card in ``out``. The
command line is ``quattro_ros.cli.train``; ``train(TrainConfig(...))`` or
``train(system=..., data=..., out=...)`` runs it from Python.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# Per-system defaults taken from the paper's configs (docs/reference.md, "The transformer").
SYSTEM_DEFAULTS = {
    "cartpole": dict(prompt_len=5, ff=256),
    "quadrotor": dict(prompt_len=1, ff=512),
}
TASK_FF = 256       # a task robot's default feed-forward width (the cart-pole's); its prompt is the task file's


def training_defaults(system) -> dict:
    """``prompt_len`` and ``ff`` for a model of ``system`` (a ``System``): a built-in system's paper
    config, a task robot's prompt length from its task file."""
    from quattro_ros.assembly.factory import is_task
    if is_task(system):
        return dict(prompt_len=system.default_prompt_len, ff=TASK_FF)
    return SYSTEM_DEFAULTS[system.name]


@dataclass
class TrainConfig:
    """One training run. ``system`` is a built-in system's name or a task file's path
    (the card records the task: ``task_fingerprint``, ``task_file``); ``data`` is the
    collector's ``.npz`` (with its ``.json`` sidecar) or a list of them (concatenated:
    ``dataset.load_datasets``), collected on that system; ``out`` the checkpoint
    directory; ``prompt_len`` and ``ff`` of ``None`` take ``training_defaults``;
    ``command_line`` is recorded in the model card.
    """
    system: str
    data: str | Path | list
    out: str | Path
    prompt_len: int | None = None
    d_model: int = 128
    nhead: int = 4
    ff: int | None = None
    layers: int = 3
    dropout: float = 0.1
    epochs: int = 100
    max_steps: int | None = None     # stop after this many optimizer steps (a budget equal across models)
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 0.0
    warmup_steps: int = 200          # linear learning-rate warm-up steps
    clip_grad: float = 1.0           # gradient-norm clip (0: off)
    device: str = "cpu"              # cpu or cuda[:i]
    patience: int = 10               # epochs without validation improvement before stopping
    val_fraction: float = 0.1        # fraction of initial states held out
    max_samples: int | None = None   # a random subset of this many samples
    seed: int = 0
    threads: int = 2                 # torch intra-op threads
    time_limit_min: float | None = None
    no_progress: bool = False
    init: str | Path | None = None   # continue from this checkpoint (same architecture)
    command_line: str | None = None


def _evaluate(model, x, p, y, batch_size: int) -> tuple[float, float]:
    """(normalized-gain MSE, raw-gain MSE) over a split."""
    import torch

    model.eval()
    se_n, se_raw, count = 0.0, 0.0, 0
    with torch.inference_mode():
        for i in range(0, x.shape[0], batch_size):
            out, ref = model(x[i:i + batch_size], p[i:i + batch_size]), y[i:i + batch_size]
            se_n += float(((out - ref) ** 2).sum())
            se_raw += float(((model.denormalize_gains(out) - model.denormalize_gains(ref)) ** 2).sum())
            count += out.numel()
    return se_n / max(count, 1), se_raw / max(count, 1)


def _plot(history: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ep = [h["epoch"] for h in history]
    ax.semilogy(ep, [h["train_loss"] for h in history], label="train")
    if any(h.get("val_loss") is not None for h in history):
        ax.semilogy(ep, [h["val_loss"] for h in history], label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (normalized gains)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def train(config: TrainConfig | None = None, log=print, **options) -> dict:
    """Run training as configured by ``config``, with ``options`` (``TrainConfig``'s
    fields, by keyword) replacing its values. Returns a summary dict.
    """
    cfg = dataclasses.replace(config, **options) if config is not None else TrainConfig(**options)
    import torch
    from tqdm import tqdm

    from quattro_ros.assembly.factory import resolve_system, task_record
    from quattro_ros.network.checkpoint import save_checkpoint
    from quattro_ros.learning.dataset import load_datasets, split_by_start
    from quattro_ros.network.model import GainTransformer

    system = resolve_system(cfg.system)
    task = task_record(system, cfg.system)
    defaults = training_defaults(system)
    prompt_len = cfg.prompt_len if cfg.prompt_len is not None else defaults["prompt_len"]
    ff = cfg.ff if cfg.ff is not None else defaults["ff"]
    torch.set_num_threads(max(1, cfg.threads))
    device = torch.device(cfg.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit(f"quattro train: --device {cfg.device} requested but CUDA is not available")
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)

    data = load_datasets(cfg.data, prompt_len, system=system.name, max_samples=cfg.max_samples, seed=cfg.seed,
                         fingerprint=task and task["fingerprint"])
    tr_idx, va_idx = split_by_start(data.start_id, cfg.val_fraction, seed=cfg.seed)
    if len(tr_idx) == 0:
        raise SystemExit("quattro train: no training samples")
    train_set, val_set = data.subset(tr_idx), data.subset(va_idx)
    stats = train_set.normalizer_stats()
    log(f"data {cfg.data}: {len(data)} samples from {len(np.unique(data.start_id))} starts "
        f"(T={data.horizon}, n={data.n}, m={data.m}, p={prompt_len}); train {len(train_set)}, val {len(val_set)}")

    model = GainTransformer(data.n, data.m, data.horizon, prompt_len, d_model=cfg.d_model, nhead=cfg.nhead,
                            dim_feedforward=ff, num_layers=cfg.layers, dropout=cfg.dropout)
    model.set_normalizer(**stats)
    init = None
    if cfg.init:
        card = _initialize(model, cfg.init, system)
        # The card keeps what the run started from: the init file may be replaced later.
        init = dict(path=str(cfg.init), weights_sha256=card.get("weights_sha256"), metrics=card.get("metrics"),
                    command=card.get("command"))
        log(f"initialized from {cfg.init} (val MSE {card.get('metrics', {}).get('val_mse_normalized')})")
    log(f"model: d_model {cfg.d_model}, {cfg.nhead} heads, ff {ff}, {cfg.layers} layers, "
        f"{model.num_parameters():,} parameters")

    def tensors(ds):
        with torch.no_grad():
            x = model.normalize_states(torch.from_numpy(ds.x_err))
            p = model.normalize_gains(torch.from_numpy(ds.prompt))
            y = model.normalize_gains(torch.from_numpy(ds.target))
        return x.contiguous(), p.contiguous(), y.contiguous()

    xt, pt, yt = tensors(train_set)
    xv, pv, yv = tensors(val_set) if len(val_set) else (None, None, None)
    model.to(device)
    xt, pt, yt = xt.to(device), pt.to(device), yt.to(device)
    if xv is not None:
        xv, pv, yv = xv.to(device), pv.to(device), yv.to(device)

    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    warmup = max(0, cfg.warmup_steps)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda step: min(1.0, (step + 1) / warmup) if warmup else 1.0)
    bs = max(1, cfg.batch_size)
    steps_per_epoch = math.ceil(len(train_set) / bs)
    deadline = time.monotonic() + cfg.time_limit_min * 60 if cfg.time_limit_min else None
    t0 = time.monotonic()
    history, best, best_epoch, stale, steps = [], math.inf, -1, 0, 0
    best_metrics: dict = {}
    stop_reason = "epochs"

    for epoch in range(1, cfg.epochs + 1):
        model.train()
        perm = torch.from_numpy(rng.permutation(len(train_set))).to(device)
        total, seen = 0.0, 0
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch}/{cfg.epochs}", leave=False,
                   disable=cfg.no_progress, file=sys.stderr)
        out_of_time = out_of_steps = False
        for s in bar:
            b = perm[s * bs:(s + 1) * bs]
            loss = torch.nn.functional.mse_loss(model(xt[b], pt[b]), yt[b])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.clip_grad > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.clip_grad)
            opt.step()
            sched.step()
            total += loss.item() * len(b)
            seen += len(b)
            steps += 1
            if s % 10 == 0:
                bar.set_postfix(loss=f"{total / seen:.4g}")
            if deadline and time.monotonic() > deadline:
                out_of_time = True
                break
            if cfg.max_steps and steps >= cfg.max_steps:
                out_of_steps = True
                break
        bar.close()
        train_loss = total / max(seen, 1)
        if xv is not None:
            val_n, val_raw = _evaluate(model, xv, pv, yv, 4 * bs)
        else:  # no validation split: select on the training loss
            val_n, val_raw = _evaluate(model, xt, pt, yt, 4 * bs)
        history.append(dict(epoch=epoch, train_loss=train_loss, val_loss=val_n, val_raw_mse=val_raw,
                            time_s=time.monotonic() - t0))
        improved = val_n < best
        if improved:
            best, best_epoch, stale = val_n, epoch, 0
            best_metrics = dict(val_mse_normalized=val_n, val_mse_raw=val_raw, train_mse_normalized=train_loss,
                                best_epoch=epoch, validation="held-out starts" if xv is not None else "training set")
            elapsed = time.monotonic() - t0
            save_checkpoint(model, out, system=system.name, task=task, data=data.meta, metrics=best_metrics,
                            command=cfg.command_line, seed=cfg.seed, training_time_s=elapsed,
                            extra=dict(training=_train_config(cfg, prompt_len, ff, len(train_set), len(val_set), init)))
        else:
            stale += 1
        log(f"epoch {epoch:3d}  train {train_loss:.5g}  val {val_n:.5g}  val raw {val_raw:.5g}  "
            f"{time.monotonic() - t0:7.1f} s{'  *' if improved else ''}")
        if out_of_time or out_of_steps:
            stop_reason = "time limit" if out_of_time else f"max steps ({cfg.max_steps})"
            break
        if stale >= cfg.patience:
            stop_reason = f"early stop (no improvement for {cfg.patience} epochs)"
            break

    elapsed = time.monotonic() - t0
    _plot(history, out / "loss_curve.png")
    # Final card update: total training time, the history and why training stopped.
    from quattro_ros.network.checkpoint import load_checkpoint

    best_model, _ = load_checkpoint(out)
    save_checkpoint(best_model, out, system=system.name, task=task, data=data.meta, metrics=best_metrics,
                    command=cfg.command_line, seed=cfg.seed, training_time_s=elapsed,
                    extra=dict(argv=list(sys.argv), training={**_train_config(cfg, prompt_len, ff, len(train_set), len(val_set), init),
                                         "stop_reason": stop_reason, "epochs_run": len(history), "steps_run": steps,
                                         "history": history}))
    log(f"best epoch {best_epoch}: val MSE {best:.5g} (normalized), {best_metrics.get('val_mse_raw', float('nan')):.5g} "
        f"(raw); {stop_reason}; {elapsed:.1f} s; checkpoint in {out}")
    return dict(out=str(out), best_epoch=best_epoch, metrics=best_metrics, history=history, stop_reason=stop_reason,
                steps=steps, training_time_s=elapsed)


def _initialize(model, path, system) -> dict:
    """Load ``path``'s weights and normalizer into ``model``; refuse a different architecture or a
    model of another system or task."""
    from quattro_ros.network.checkpoint import expectations, load_checkpoint

    init, card = load_checkpoint(path, expect=expectations(system, model.horizon, model.prompt_len))
    keys = ("d_model", "nhead", "dim_feedforward", "num_layers")
    mine, theirs = model.config(), card["architecture"]
    differ = [f"{k} {theirs.get(k)} (options say {mine[k]})" for k in keys if theirs.get(k) != mine[k]]
    if differ:
        raise SystemExit(f"quattro train: --init {path} has {', '.join(differ)}")
    model.load_state_dict(init.state_dict())
    return card


def _train_config(cfg, prompt_len, ff, n_train, n_val, init=None) -> dict:
    return dict(optimizer="Adam", lr=cfg.lr, warmup_steps=cfg.warmup_steps, clip_grad=cfg.clip_grad,
                device=cfg.device, weight_decay=cfg.weight_decay, batch_size=cfg.batch_size,
                epochs=cfg.epochs, max_steps=cfg.max_steps, patience=cfg.patience, val_fraction=cfg.val_fraction,
                max_samples=cfg.max_samples, threads=cfg.threads, time_limit_min=cfg.time_limit_min,
                prompt_len=prompt_len, ff=ff, n_train=n_train, n_val=n_val, loss="MSE on normalized gain tokens",
                init=init)
