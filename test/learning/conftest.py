"""Fixtures for the learning/inference tests: synthetic collector output and tiny checkpoints."""
from __future__ import annotations

import pytest
import torch

from learning_helpers import TINY, write_synthetic

torch.set_num_threads(1)


@pytest.fixture
def synthetic(tmp_path):
    def make(**kw):
        path = tmp_path / kw.pop("name", "data.npz")
        arrays = write_synthetic(path, **kw)
        return path, arrays
    return make


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    """A saved tiny cart-pole-shaped model (T=12, p=3) with a non-trivial normalizer."""
    from quattro_ros.network.checkpoint import save_checkpoint
    from quattro_ros.network.model import GainTransformer

    torch.manual_seed(0)
    model = GainTransformer(4, 1, 12, 3, **TINY)
    model.set_normalizer(x_mean=[0.1, 0, -0.1, 0], x_std=[0.3, 1.0, 0.2, 2.0], g_mean=[0.5, 1, 2, 3, 4],
                         g_std=[1, 2, 3, 4, 5])
    out = tmp_path_factory.mktemp("ckpt") / "tiny"
    save_checkpoint(model, out, system="cartpole", data={"file": "synthetic"}, metrics={"val_mse_normalized": 1.0},
                    command="pytest", seed=0, training_time_s=0.0)
    return out


@pytest.fixture(scope="session")
def tiny_onnx(tiny_checkpoint):
    from quattro_ros.inference.onnx_export import export_onnx

    report = export_onnx(tiny_checkpoint)
    return tiny_checkpoint, report
