"""``quattro train``: the command line of ``quattro_ros.learning.train``.

Flags are ``TrainConfig``'s fields (defaults from there); the namespace becomes
one ``TrainConfig``, and the equivalent command with every option spelled out
goes into the model card.
"""
from __future__ import annotations

import argparse
import shlex
import sys

from quattro_ros.learning.train import SYSTEM_DEFAULTS, TASK_FF, TrainConfig, train, training_defaults


def configure(parser: argparse.ArgumentParser) -> None:
    D = TrainConfig
    parser.add_argument("--system", required=True, metavar="SYSTEM",
                        help=f"{' or '.join(sorted(SYSTEM_DEFAULTS))}, or the path of a task file (a robot from "
                             "its MJCF or URDF; the card records the task's fingerprint)")
    parser.add_argument("--data", required=True, nargs="+",
                        help="collector output (.npz with a .json sidecar); several files are concatenated "
                             "(e.g. exact iLQR's data and a DAgger set)")
    parser.add_argument("--out", required=True, help="output directory for the checkpoint and model card")
    parser.add_argument("--prompt-len", type=int, default=None,
                        help="default: cartpole 5, quadrotor 1, a task robot its task file's prompt_len")
    parser.add_argument("--d-model", type=int, default=D.d_model)
    parser.add_argument("--nhead", type=int, default=D.nhead)
    parser.add_argument("--ff", type=int, default=None,
                        help=f"feed-forward width; default: cartpole 256, quadrotor 512, a task robot {TASK_FF}")
    parser.add_argument("--layers", type=int, default=D.layers)
    parser.add_argument("--dropout", type=float, default=D.dropout)
    parser.add_argument("--epochs", type=int, default=D.epochs)
    parser.add_argument("--max-steps", type=int, default=D.max_steps,
                        help="stop after this many optimizer steps (an equal budget across architectures)")
    parser.add_argument("--batch-size", type=int, default=D.batch_size)
    parser.add_argument("--lr", type=float, default=D.lr)
    parser.add_argument("--weight-decay", type=float, default=D.weight_decay)
    parser.add_argument("--warmup-steps", type=int, default=D.warmup_steps, help="linear learning-rate warm-up steps")
    parser.add_argument("--clip-grad", type=float, default=D.clip_grad, help="gradient-norm clip (0: off)")
    parser.add_argument("--device", default=D.device, help="cpu or cuda[:i]")
    parser.add_argument("--patience", type=int, default=D.patience, help="epochs without validation improvement before stopping")
    parser.add_argument("--val-fraction", type=float, default=D.val_fraction, help="fraction of initial states held out")
    parser.add_argument("--max-samples", type=int, default=None, help="use a random subset of this many samples")
    parser.add_argument("--seed", type=int, default=D.seed)
    parser.add_argument("--threads", type=int, default=D.threads, help="torch intra-op threads")
    parser.add_argument("--time-limit-min", type=float, default=None, help="stop after this many minutes of training")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--init", default=None,
                        help="continue from this checkpoint: its weights and normalizer; the architecture "
                             "options must match it")


def command_line(args: argparse.Namespace) -> str:
    """The equivalent ``quattro train`` command with every option spelled out (reproducible)."""
    parts = ["quattro", "train"]
    for key, value in vars(args).items():
        if key in ("command_line", "argv") or value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        if isinstance(value, list):
            parts += [flag, *map(str, value)]
        else:
            parts += [flag] if value is True else [flag, str(value)]
    return shlex.join(parts)


def run(args: argparse.Namespace) -> int:
    from quattro_ros.assembly.factory import resolve_system
    from quattro_ros.learning.dataset import DatasetError
    from quattro_ros.systems import InputError

    try:
        defaults = training_defaults(resolve_system(args.system))
        if args.prompt_len is None:
            args.prompt_len = defaults["prompt_len"]
        if args.ff is None:
            args.ff = defaults["ff"]
        if not getattr(args, "command_line", None):
            args.command_line = command_line(args)
        train(TrainConfig(**vars(args)))
    except (DatasetError, InputError) as exc:
        print(f"quattro train: {exc}", file=sys.stderr)
        return 2
    return 0
