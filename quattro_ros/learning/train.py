"""``quattro train``: fit a gain transformer to collected iLQR-in-MPC data.

Adam on the MSE of normalized gain tokens, early stopping on the validation
loss (split by initial state), a progress bar, one log line per epoch, a
loss-curve PNG, and the best checkpoint with its model card in ``--out``.
"""
from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np

# Per-system defaults taken from the paper's configs (docs/reference.md, "The transformer").
SYSTEM_DEFAULTS = {
    "cartpole": dict(prompt_len=5, ff=256),
    "quadrotor": dict(prompt_len=1, ff=512),
}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--system", required=True, choices=sorted(SYSTEM_DEFAULTS))
    parser.add_argument("--data", required=True, help="collector output (.npz with a .json sidecar)")
    parser.add_argument("--out", required=True, help="output directory for the checkpoint and model card")
    parser.add_argument("--prompt-len", type=int, default=None, help="default: cartpole 5, quadrotor 1")
    parser.add_argument("--d-model", type=int, default=128)
    parser.add_argument("--nhead", type=int, default=4)
    parser.add_argument("--ff", type=int, default=None, help="feed-forward width; default: cartpole 256, quadrotor 512")
    parser.add_argument("--layers", type=int, default=3)
    parser.add_argument("--dropout", type=float, default=0.1)
    parser.add_argument("--epochs", type=int, default=100)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--weight-decay", type=float, default=0.0)
    parser.add_argument("--warmup-steps", type=int, default=200, help="linear learning-rate warm-up steps")
    parser.add_argument("--clip-grad", type=float, default=1.0, help="gradient-norm clip (0: off)")
    parser.add_argument("--device", default="cpu", help="cpu or cuda[:i]")
    parser.add_argument("--patience", type=int, default=10, help="epochs without validation improvement before stopping")
    parser.add_argument("--val-fraction", type=float, default=0.1, help="fraction of initial states held out")
    parser.add_argument("--max-samples", type=int, default=None, help="use a random subset of this many samples")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2, help="torch intra-op threads")
    parser.add_argument("--time-limit-min", type=float, default=None, help="stop after this many minutes of training")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--init", default=None,
                        help="continue from this checkpoint: its weights and normalizer; the architecture "
                             "options must match it")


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


def train(args: argparse.Namespace, log=print) -> dict:
    """Run training as configured by ``args`` (the CLI namespace). Returns a summary dict."""
    import torch
    from tqdm import tqdm

    from quattro_ros.network.checkpoint import save_checkpoint
    from quattro_ros.learning.dataset import load_dataset, split_by_start
    from quattro_ros.network.model import GainTransformer

    defaults = SYSTEM_DEFAULTS[args.system]
    prompt_len = args.prompt_len if args.prompt_len is not None else defaults["prompt_len"]
    ff = args.ff if args.ff is not None else defaults["ff"]
    torch.set_num_threads(max(1, args.threads))
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit(f"quattro train: --device {args.device} requested but CUDA is not available")
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    data = load_dataset(args.data, prompt_len, system=args.system, max_samples=args.max_samples, seed=args.seed)
    tr_idx, va_idx = split_by_start(data.start_id, args.val_fraction, seed=args.seed)
    if len(tr_idx) == 0:
        raise SystemExit("quattro train: no training samples")
    train_set, val_set = data.subset(tr_idx), data.subset(va_idx)
    stats = train_set.normalizer_stats()
    log(f"data {args.data}: {len(data)} samples from {len(np.unique(data.start_id))} starts "
        f"(T={data.horizon}, n={data.n}, m={data.m}, p={prompt_len}); train {len(train_set)}, val {len(val_set)}")

    model = GainTransformer(data.n, data.m, data.horizon, prompt_len, d_model=args.d_model, nhead=args.nhead,
                            dim_feedforward=ff, num_layers=args.layers, dropout=args.dropout)
    model.set_normalizer(**stats)
    init = None
    if args.init:
        card = _initialize(model, args.init, args.system)
        # The card keeps what the run started from: the init file may be replaced later.
        init = dict(path=str(args.init), weights_sha256=card.get("weights_sha256"), metrics=card.get("metrics"),
                    command=card.get("command"))
        log(f"initialized from {args.init} (val MSE {card.get('metrics', {}).get('val_mse_normalized')})")
    log(f"model: d_model {args.d_model}, {args.nhead} heads, ff {ff}, {args.layers} layers, "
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

    opt = torch.optim.Adam(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    warmup = max(0, args.warmup_steps)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda step: min(1.0, (step + 1) / warmup) if warmup else 1.0)
    bs = max(1, args.batch_size)
    steps_per_epoch = math.ceil(len(train_set) / bs)
    deadline = time.monotonic() + args.time_limit_min * 60 if args.time_limit_min else None
    t0 = time.monotonic()
    history, best, best_epoch, stale = [], math.inf, -1, 0
    best_metrics: dict = {}
    stop_reason = "epochs"

    for epoch in range(1, args.epochs + 1):
        model.train()
        perm = torch.from_numpy(rng.permutation(len(train_set))).to(device)
        total, seen = 0.0, 0
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch}/{args.epochs}", leave=False,
                   disable=args.no_progress, file=sys.stderr)
        out_of_time = False
        for s in bar:
            b = perm[s * bs:(s + 1) * bs]
            loss = torch.nn.functional.mse_loss(model(xt[b], pt[b]), yt[b])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if args.clip_grad > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), args.clip_grad)
            opt.step()
            sched.step()
            total += loss.item() * len(b)
            seen += len(b)
            if s % 10 == 0:
                bar.set_postfix(loss=f"{total / seen:.4g}")
            if deadline and time.monotonic() > deadline:
                out_of_time = True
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
            save_checkpoint(model, out, system=args.system, data=data.meta, metrics=best_metrics,
                            command=getattr(args, "command_line", None), seed=args.seed, training_time_s=elapsed,
                            extra=dict(training=_train_config(args, prompt_len, ff, len(train_set), len(val_set), init)))
        else:
            stale += 1
        log(f"epoch {epoch:3d}  train {train_loss:.5g}  val {val_n:.5g}  val raw {val_raw:.5g}  "
            f"{time.monotonic() - t0:7.1f} s{'  *' if improved else ''}")
        if out_of_time:
            stop_reason = "time limit"
            break
        if stale >= args.patience:
            stop_reason = f"early stop (no improvement for {args.patience} epochs)"
            break

    elapsed = time.monotonic() - t0
    _plot(history, out / "loss_curve.png")
    # Final card update: total training time, the history and why training stopped.
    from quattro_ros.network.checkpoint import load_checkpoint

    best_model, _ = load_checkpoint(out)
    save_checkpoint(best_model, out, system=args.system, data=data.meta, metrics=best_metrics,
                    command=getattr(args, "command_line", None), seed=args.seed, training_time_s=elapsed,
                    extra=dict(argv=list(sys.argv), training={**_train_config(args, prompt_len, ff, len(train_set), len(val_set), init),
                                         "stop_reason": stop_reason, "epochs_run": len(history),
                                         "history": history}))
    log(f"best epoch {best_epoch}: val MSE {best:.5g} (normalized), {best_metrics.get('val_mse_raw', float('nan')):.5g} "
        f"(raw); {stop_reason}; {elapsed:.1f} s; checkpoint in {out}")
    return dict(out=str(out), best_epoch=best_epoch, metrics=best_metrics, history=history, stop_reason=stop_reason,
                training_time_s=elapsed)


def _initialize(model, path, system: str) -> dict:
    """Load ``path``'s weights and normalizer into ``model``; refuse a different architecture."""
    from quattro_ros.network.checkpoint import load_checkpoint

    init, card = load_checkpoint(path, expect={"system": system, "horizon": model.horizon,
                                               "prompt_len": model.prompt_len, "n": model.n, "m": model.m})
    keys = ("d_model", "nhead", "dim_feedforward", "num_layers")
    mine, theirs = model.config(), card["architecture"]
    differ = [f"{k} {theirs.get(k)} (options say {mine[k]})" for k in keys if theirs.get(k) != mine[k]]
    if differ:
        raise SystemExit(f"quattro train: --init {path} has {', '.join(differ)}")
    model.load_state_dict(init.state_dict())
    return card


def _train_config(args, prompt_len, ff, n_train, n_val, init=None) -> dict:
    return dict(optimizer="Adam", lr=args.lr, warmup_steps=args.warmup_steps, clip_grad=args.clip_grad,
                device=args.device, weight_decay=args.weight_decay, batch_size=args.batch_size,
                epochs=args.epochs, patience=args.patience, val_fraction=args.val_fraction,
                max_samples=args.max_samples, threads=args.threads, time_limit_min=args.time_limit_min,
                prompt_len=prompt_len, ff=ff, n_train=n_train, n_val=n_val, loss="MSE on normalized gain tokens",
                init=init)


def command_line(args: argparse.Namespace) -> str:
    """The equivalent ``quattro train`` command with every option spelled out (reproducible)."""
    parts = ["quattro", "train"]
    for key, value in vars(args).items():
        if key in ("command_line", "argv") or value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        parts += [flag] if value is True else [flag, str(value)]
    return shlex.join(parts)


def run(args: argparse.Namespace) -> int:
    defaults = SYSTEM_DEFAULTS[args.system]
    if args.prompt_len is None:
        args.prompt_len = defaults["prompt_len"]
    if args.ff is None:
        args.ff = defaults["ff"]
    if not getattr(args, "command_line", None):
        args.command_line = command_line(args)
    from quattro_ros.learning.dataset import DatasetError

    try:
        train(args)
    except DatasetError as exc:
        print(f"quattro train: {exc}", file=sys.stderr)
        return 2
    return 0
