"""Save and load a gain transformer: safetensors weights plus a JSON model card.

A checkpoint is a directory holding ``model.safetensors`` and ``model_card.json``
(``save_checkpoint`` writes both). Loading executes no code: the weights are
read with safetensors, the architecture and everything else from the JSON card.
``load_checkpoint(path, expect=...)`` checks the card against the running
configuration and refuses a mismatch with one message naming every difference.
A model of a task robot (``sim_bridge.task``) names its task in the card
(``task_fingerprint``, ``task_file``) and loads only for that task.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import subprocess
from pathlib import Path

import torch

from quattro_ros.network.model import GainTransformer
from quattro_ros.paths import shown_path

WEIGHTS_NAME = "model.safetensors"
CARD_NAME = "model_card.json"
CARD_FORMAT = 1

# expect key -> (card key, words used in the mismatch message)
_EXPECT_FIELDS = {
    "system": ("system", "system {}"),
    "horizon": ("horizon", "horizon {}"),
    "prompt_len": ("prompt_len", "prompt {}"),
    "n": ("n", "state size n={}"),
    "m": ("m", "input size m={}"),
}

# expect keys about the task robot: the fingerprint is compared (None: a built-in system, no task);
# the file only names the running task in the message.
_TASK_FIELDS = ("task_fingerprint", "task_file")


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable, inconsistent or made for another configuration."""


def code_version() -> str:
    """Package version plus the git commit of the source tree when there is one."""
    from quattro_ros import __version__

    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty", "--abbrev=12"],
                             capture_output=True, text=True, timeout=5)
        if out.returncode == 0 and out.stdout.strip():
            return f"{__version__}+git.{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return __version__


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def resolve_paths(path) -> tuple[Path, Path]:
    """(weights file, card file) for a checkpoint directory or its .safetensors file."""
    path = Path(path)
    if path.is_dir():
        return path / WEIGHTS_NAME, path / CARD_NAME
    if path.suffix == ".json":
        return path.with_name(WEIGHTS_NAME), path
    return path, path.with_name(CARD_NAME)


def save_checkpoint(model: GainTransformer, out_dir, *, system: str, data: dict | None = None,
                    metrics: dict | None = None, command: str | None = None, seed: int | None = None,
                    training_time_s: float | None = None, extra: dict | None = None,
                    task: dict | None = None) -> Path:
    """Write ``out_dir/model.safetensors`` and ``out_dir/model_card.json``; returns ``out_dir``.

    ``task``: a task robot's ``{"path": ..., "fingerprint": ...}`` (``assembly.factory.task_record``),
    which the card keeps as ``task_file`` and ``task_fingerprint``."""
    from safetensors.torch import save_file

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    weights, card_path = out_dir / WEIGHTS_NAME, out_dir / CARD_NAME
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    tmp = weights.with_suffix(".safetensors.tmp")
    save_file(state, str(tmp), metadata={"format": "quattro-gain-transformer", "system": system})
    os.replace(tmp, weights)
    card = {
        "format": CARD_FORMAT,
        "kind": "quattro gain transformer",
        "system": system,
        "horizon": model.horizon,
        "prompt_len": model.prompt_len,
        "n": model.n,
        "m": model.m,
        **({"task_fingerprint": task["fingerprint"], "task_file": task["path"]} if task else {}),
        "token_dim": model.token_dim,
        "token_layout": "[k | K row-major] per time step",
        "sequence_layout": "states x_err_0..x_err_T, prompt steps T-p..T-1 (time order), "
                           "targets steps T-p-1..0 (reverse time); output flipped to time order",
        "architecture": {"class": "GainTransformer", **model.config(), "activation": "relu",
                         "norm_first": False, "layer_norm_eps": 1e-5, "positional_encoding": "sinusoidal",
                         "attention_mask": "causal", "num_parameters": model.num_parameters()},
        "normalizer": model.normalizer(),
        "data": data or {},
        "metrics": metrics or {},
        "command": command,
        "seed": seed,
        "code_version": code_version(),
        "training_time_s": training_time_s,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "weights_file": WEIGHTS_NAME,
        "weights_sha256": _sha256(weights),
    }
    if extra:
        card.update(extra)
    tmp = card_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(card, indent=2, default=_json_default) + "\n")
    os.replace(tmp, card_path)
    return out_dir


def _json_default(obj):
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


def read_card(path) -> dict:
    """The model card of a checkpoint (directory, .safetensors or the card itself)."""
    _, card_path = resolve_paths(path)
    if not card_path.is_file():
        raise CheckpointError(f"checkpoint {path}: no model card at {card_path}")
    try:
        card = json.loads(card_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"checkpoint {path}: model card {card_path} is not valid JSON ({exc})") from exc
    if not isinstance(card, dict) or "architecture" not in card:
        raise CheckpointError(f"checkpoint {path}: model card {card_path} has no 'architecture' section")
    return card


def expectations(system, horizon: int, prompt_len: int) -> dict:
    """What a model must have been trained for to run on ``system`` (a ``System``) with this horizon and
    prompt: its system's name and sizes, and its task robot's fingerprint (None: a built-in system)."""
    fingerprint = getattr(system, "fingerprint", "") or None
    return {"system": system.name, "horizon": horizon, "prompt_len": prompt_len, "n": system.n, "m": system.m,
            "task_fingerprint": fingerprint, "task_file": getattr(system, "task_path", None) if fingerprint else None}


def _task_words(fingerprint, task_file) -> str:
    if not fingerprint:
        return "no task (a built-in system)"
    return f"task fingerprint {fingerprint[:12]}…" + (f" ({shown_path(task_file)})" if task_file else "")


def check_expectations(card: dict, expect: dict | None, where: str = "checkpoint") -> None:
    """Raise ``CheckpointError`` naming every field where ``card`` differs from ``expect``."""
    if not expect:
        return
    unknown = set(expect) - set(_EXPECT_FIELDS) - set(_TASK_FIELDS)
    if unknown:
        raise ValueError(f"unknown expectation keys {sorted(unknown)}; "
                         f"use {sorted(_EXPECT_FIELDS) + list(_TASK_FIELDS)}")
    have, want = [], []
    for key, value in expect.items():
        if value is None or key in _TASK_FIELDS:
            continue
        card_key, words = _EXPECT_FIELDS[key]
        got = card.get(card_key, card.get("architecture", {}).get(card_key))
        if got != value:
            have.append(words.format(got))
            want.append(words.format(value))
    hint = ""
    if "task_fingerprint" in expect and card.get("task_fingerprint") != expect["task_fingerprint"]:
        have.append(_task_words(card.get("task_fingerprint"), card.get("task_file")))
        want.append(_task_words(expect["task_fingerprint"], expect.get("task_file")))
        if expect["task_fingerprint"]:
            task_file = shown_path(expect["task_file"]) if expect.get("task_file") else "PATH"
            hint = f": retrain it for this task (quattro collect / quattro train --system {task_file})"
    if have:
        raise CheckpointError(f"{where} was trained for {', '.join(have)}; "
                              f"this controller runs {', '.join(want)}{hint}")


def load_checkpoint(path, expect: dict | None = None, map_location: str = "cpu",
                    verify_hash: bool = True) -> tuple[GainTransformer, dict]:
    """Load (model in eval mode, card). ``expect`` may hold system, horizon, prompt_len, n, m and a
    task robot's task_fingerprint, task_file (``expectations``)."""
    weights, card_path = resolve_paths(path)
    if not Path(path).exists():
        raise CheckpointError(f"checkpoint {path} does not exist")
    if not weights.is_file():
        raise CheckpointError(f"checkpoint {path}: no weights file at {weights}")
    card = read_card(path)
    check_expectations(card, expect, where=f"checkpoint {path}")

    if verify_hash and card.get("weights_sha256") and _sha256(weights) != card["weights_sha256"]:
        raise CheckpointError(f"checkpoint {path}: {weights.name} does not match the sha256 in its model card "
                              "(file corrupted or replaced)")
    try:
        from safetensors import SafetensorError
    except ImportError:  # older safetensors
        SafetensorError = Exception  # noqa: N806
    try:
        from safetensors.torch import load_file

        state = load_file(str(weights), device=map_location)
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"checkpoint {path}: cannot read {weights.name} as safetensors "
                              f"(truncated or corrupted?): {exc}") from exc

    arch = card["architecture"]
    try:
        model = GainTransformer(**{k: arch[k] for k in ("n", "m", "horizon", "prompt_len", "d_model", "nhead",
                                                         "dim_feedforward", "num_layers", "dropout")})
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {path}: model card architecture is incomplete or invalid: {exc}") from exc
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    shapes = [f"{k}: file {tuple(state[k].shape)} vs card {tuple(v.shape)}"
              for k, v in expected.items() if k in state and tuple(state[k].shape) != tuple(v.shape)]
    if missing or unexpected or shapes:
        parts = []
        if shapes:
            parts.append("shape mismatch " + "; ".join(shapes[:5]) + (" ..." if len(shapes) > 5 else ""))
        if missing:
            parts.append(f"missing tensors {missing[:5]}")
        if unexpected:
            parts.append(f"unexpected tensors {unexpected[:5]}")
        raise CheckpointError(f"checkpoint {path}: weights do not match the model card's architecture: "
                              + "; ".join(parts))
    model.load_state_dict({k: v.to(torch.float32) for k, v in state.items()}, strict=True)
    model.to(map_location).eval()
    return model, card
