"""``quattro export-hls``: a checkpoint -> the HLS kernel's weights and config (``inference.fpga.export``)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quattro_ros.inference.fpga.layout import FpgaError, KernelDims, dims_from_model
from quattro_ros.inference.fpga.export import check_round_trip, export


def _fixed_pair(text: str) -> tuple[int, int]:
    try:
        w, i = (int(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--fixed takes W,I (e.g. 16,6), got {text!r}") from exc
    if not 0 < i < w <= 64:
        raise argparse.ArgumentTypeError(f"--fixed needs 0 < I < W <= 64, got {w},{i}")
    return w, i


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True, help="checkpoint directory (model.safetensors + model_card.json)")
    parser.add_argument("--out", default=None, help="output folder (default: <model>/hls)")
    parser.add_argument("--check", action="store_true", help="read the files back and compare with the checkpoint")
    parser.add_argument("--fixed", type=_fixed_pair, action="append", default=[], metavar="W,I",
                        help="also write the weights as ap_fixed<W,I> words (repeatable)")
    parser.add_argument("--vectors", type=int, default=0, metavar="N",
                        help="also write N random decoder inputs and torch's outputs for the C++ testbench")
    parser.add_argument("--seed", type=int, default=0, help="seed of the test vectors")


def run(args) -> int:
    from quattro_ros.network.checkpoint import CheckpointError, load_checkpoint

    try:
        model, card = load_checkpoint(args.model)
    except CheckpointError as exc:
        print(f"quattro export-hls: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path(args.model) / "hls"
    source = f"{args.model} (system {card.get('system')}, sha256 {str(card.get('weights_sha256'))[:12]})"
    try:
        written = export(model, out, args.fixed, args.vectors, args.seed, source)
    except FpgaError as exc:
        print(f"quattro export-hls: {exc}", file=sys.stderr)
        return 2
    dims: KernelDims = dims_from_model(model)
    print(f"kernel shape: {dims.as_dict()} ({dims.weight_words} weight words)")
    for kind, path in written.items():
        print(f"  {kind:22s} {path}")
    if args.check:
        files = [p for k, p in written.items() if k.startswith("weights") and p.suffix == ".bin"]
        problems = check_round_trip(model, files)
        if problems:
            print("round trip FAILED:\n  " + "\n  ".join(problems), file=sys.stderr)
            return 1
        print(f"round trip OK: {len(files)} weight file(s) reproduce the checkpoint's decoder tensors")
    print(f"build the C simulation: make -C hls CONFIG_DIR={out}   (NUMTYPE=fixed W=12 I=5 for ap_fixed)")
    return 0
