"""Shared fixtures of the FPGA-kernel tests.

Kernel libraries are compiled once per configuration and kept in the cosim
cache (``$QUATTRO_HLS_CACHE`` or ``~/.cache/quattro_ros/hls``), so only the
first run of the suite pays for g++; backends are built once per session.
Trained checkpoints under ``models/`` are tested when present; otherwise
randomly initialised models with the paper's two configurations stand in.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from quattro_ros.inference.fpga.layout import KernelDims  # noqa: E402

from fpga_helpers import REPO, TINY, ap_types_or_skip, float_backend, needs_compiler, recorded_inputs  # noqa: E402,F401

def _shipped_checkpoints() -> list[Path]:
    return sorted(p.parent for p in (REPO / "models").glob("*/model_card.json"))


def _model_cases():
    shipped = _shipped_checkpoints()
    if shipped:
        return [pytest.param(("checkpoint", str(p)), id=p.name) for p in shipped]
    return [pytest.param(("paper", s), id=f"{s}-random") for s in ("cartpole", "quadrotor")]


def load_case(case):
    from quattro_ros.network.model import GainTransformer

    kind, what = case
    if kind == "checkpoint":
        from quattro_ros.network.checkpoint import load_checkpoint

        return load_checkpoint(what)[0]
    torch.manual_seed({"cartpole": 1, "quadrotor": 2}[what])
    model = GainTransformer.for_system(what).eval()
    with torch.no_grad():  # non-trivial layer-norm affines, as after training
        for layer in model.layers:
            for norm in (layer.norm1, layer.norm2):
                norm.weight.uniform_(0.5, 1.5)
                norm.bias.uniform_(-0.2, 0.2)
    return model


_MODELS: dict = {}



@pytest.fixture(scope="session", params=_model_cases())
def system_model(request):
    if request.param not in _MODELS:
        _MODELS[request.param] = load_case(request.param)
    return _MODELS[request.param]




@pytest.fixture(scope="session")
def tiny_model():
    from quattro_ros.network.model import GainTransformer

    torch.manual_seed(7)
    # horizon 5 -> 11 tokens; n=2, m=1 -> token_dim 3.
    return GainTransformer(n=2, m=1, horizon=5, prompt_len=2, d_model=32, nhead=4, dim_feedforward=64,
                           num_layers=2, dropout=0.1).eval()
