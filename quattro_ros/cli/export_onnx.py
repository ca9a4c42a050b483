"""``quattro export-onnx``: a checkpoint -> ONNX, checked against torch (``inference.onnx_export``)."""
from __future__ import annotations

import argparse
import sys

from quattro_ros.inference.onnx_export import DEFAULT_TOL, ExportError, export_onnx


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True, help="checkpoint directory or its model.safetensors")
    parser.add_argument("--out", default=None, help="output .onnx (default: model.onnx beside the checkpoint)")
    parser.add_argument("--tol", type=float, default=DEFAULT_TOL, help="max abs error allowed (normalized units)")
    parser.add_argument("--checks", type=int, default=8, help="number of random inputs compared")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--verbose", action="store_true", help="show the exporter's own output")


def run(args: argparse.Namespace) -> int:
    import torch

    from quattro_ros.network.checkpoint import CheckpointError

    torch.set_num_threads(max(1, args.threads))
    try:
        report = export_onnx(args.model, args.out, tol=args.tol, n_checks=args.checks, threads=args.threads,
                             quiet=not args.verbose)
    except (CheckpointError, ExportError) as exc:
        print(f"quattro export-onnx: FAILED: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {report['onnx']} ({report['exporter']} exporter, opset {report['opset']}); onnxruntime vs torch "
          f"max abs error {report['max_abs_err_normalized']:.2e} normalized, {report['max_abs_err_raw']:.2e} raw "
          f"over {report['checks']} random inputs (tolerance {report['tol']:g})")
    return 0
