import numpy as np
import pytest
import torch

from quattro_ros.control.predictor import GainPredictor, PredictorError
from quattro_ros.inference import registry
from quattro_ros.evaluation.latency import measure_latency
from quattro_ros.network.checkpoint import load_checkpoint

EXPECT = dict(system="cartpole", horizon=12, prompt_len=3, n=4, m=1)


def _inputs(seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(0, 0.3, (13, 4)), rng.normal(1, 2, (3, 5))


def test_registry_unknown_name_lists_available():
    assert registry.list_backends() == ["torch", "onnxruntime", "fpga"]
    with pytest.raises(registry.UnknownBackendError) as exc:
        registry.create_backend("tpu", "x")
    assert "torch" in str(exc.value) and "onnxruntime" in str(exc.value) and "fpga" in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_registry_missing_module_is_backend_error(monkeypatch):
    monkeypatch.setitem(registry.BACKENDS, "ghost", "quattro_ros.inference.no_such_module:Ghost")
    with pytest.raises(registry.BackendError, match="ghost"):
        registry.create_backend("ghost", "x")


def test_torch_backend_matches_model(tiny_checkpoint):
    be = registry.create_backend("torch", tiny_checkpoint, expect=EXPECT, threads=1)
    assert isinstance(be, GainPredictor) and be.name == "torch"
    model, _ = load_checkpoint(tiny_checkpoint)
    x, g = _inputs()
    out = be.predict(x, g)
    with torch.no_grad():
        ref = model.predict_gains(torch.tensor(x, dtype=torch.float32), torch.tensor(g, dtype=torch.float32))
    assert out.shape == (9, 5) and out.dtype == np.float64
    np.testing.assert_allclose(out, ref.numpy(), atol=1e-6)
    out2 = be.predict(x, g)
    assert out2 is not out and np.array_equal(out, out2)
    info = be.info()
    assert info["backend"] == "torch" and info["device"] == "cpu" and info["threads"] == 1
    be.close()


def test_torch_backend_jit_agrees(tiny_checkpoint):
    x, g = _inputs(1)
    eager = registry.create_backend("torch", tiny_checkpoint, jit=False)
    traced = registry.create_backend("torch", tiny_checkpoint, jit=True)
    assert not eager.info()["jit"] and traced.info()["jit"], traced.info()["jit_error"]
    a, b = eager.predict(x, g), traced.predict(x, g)
    np.testing.assert_allclose(a, b, atol=1e-5)


def test_torch_backend_refuses_mismatch_and_cuda(tiny_checkpoint):
    with pytest.raises(PredictorError, match="horizon 12, prompt 3; this controller runs horizon 30, prompt 5"):
        registry.create_backend("torch", tiny_checkpoint, expect=dict(EXPECT, horizon=30, prompt_len=5))
    if not torch.cuda.is_available():
        with pytest.raises(PredictorError, match="CUDA is not available"):
            registry.create_backend("torch", tiny_checkpoint, device="cuda")


@pytest.mark.parametrize("name", ["torch", "onnxruntime"])
def test_backend_rejects_bad_input(name, tiny_onnx):
    be = registry.create_backend(name, tiny_onnx[0], expect=EXPECT)
    x, g = _inputs()
    bad = x.copy()
    bad[3, 2] = np.nan
    with pytest.raises(PredictorError, match="non-finite"):
        be.predict(bad, g)
    g_inf = g.copy()
    g_inf[0, 0] = np.inf
    with pytest.raises(PredictorError, match="prompt_gains has non-finite"):
        be.predict(x, g_inf)
    with pytest.raises(PredictorError, match="shape"):
        be.predict(x[:-1], g)
    with pytest.raises(PredictorError, match="shape"):
        be.predict(x, g[None])
    with pytest.raises(PredictorError, match="non-finite"):
        be.predict(np.full_like(x, 1e39), g)  # overflows float32
    assert np.isfinite(be.predict(x, g)).all()  # still works after rejections
    assert be.failures == 5


def test_nan_model_raises_predictor_error(tiny_checkpoint):
    from quattro_ros.inference.torch_backend import TorchBackend

    model, _ = load_checkpoint(tiny_checkpoint)
    with torch.no_grad():
        model.head.bias[0] = float("nan")
    be = TorchBackend(model=model, expect=dict(horizon=12, prompt_len=3))
    with pytest.raises(PredictorError, match="non-finite"):
        be.predict(*_inputs())


def test_onnx_agrees_with_torch(tiny_onnx):
    ckpt, report = tiny_onnx
    assert report["check_passed"] and report["max_abs_err_normalized"] <= 1e-5
    onnx_be = registry.create_backend("onnxruntime", ckpt, expect=EXPECT, threads=1)
    assert not onnx_be.exported_now and onnx_be.info()["threads"] == 1
    torch_be = registry.create_backend("torch", ckpt, expect=EXPECT)
    for seed in range(5):
        x, g = _inputs(seed)
        np.testing.assert_allclose(onnx_be.predict(x, g), torch_be.predict(x, g), atol=1e-5)


def test_onnx_export_cli_and_stale_detection(tiny_onnx, tmp_path):
    from quattro_ros import cli
    from quattro_ros.inference import onnx_export
    from quattro_ros.network.checkpoint import read_card

    ckpt, _ = tiny_onnx
    card = read_card(ckpt)
    assert onnx_export.is_current(onnx_export.default_onnx_path(ckpt), card)
    assert not onnx_export.is_current(onnx_export.default_onnx_path(ckpt), {**card, "weights_sha256": "other"})
    assert cli.main(["export-onnx", "--model", str(ckpt), "--out", str(tmp_path / "m.onnx"), "--checks", "2"]) == 0
    assert (tmp_path / "m.onnx").is_file()
    assert cli.main(["export-onnx", "--model", str(tmp_path / "none")]) == 1


def test_measure_latency(tiny_checkpoint):
    be = registry.create_backend("torch", tiny_checkpoint)
    res = measure_latency(be, n_calls=20, warmup=2)
    assert res["n_calls"] == 20 and 0 < res["median_ms"] <= res["p99_ms"]


def test_onnx_backend_exports_on_the_fly_to_cache_when_read_only(tiny_checkpoint, tmp_path, monkeypatch):
    import shutil
    from pathlib import Path

    from quattro_ros.inference import onnx_export

    ro = tmp_path / "ro"
    shutil.copytree(tiny_checkpoint, ro)
    for f in ("model.onnx", "model.onnx.json"):
        (ro / f).unlink(missing_ok=True)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    real = onnx_export.export_onnx

    def export(model_path, out=None, **kw):  # the checkpoint folder is read-only (root ignores chmod)
        if Path(out).parent == ro:
            raise PermissionError(13, "Permission denied", str(out))
        return real(model_path, out, **kw)

    monkeypatch.setattr(onnx_export, "export_onnx", export)
    be = registry.create_backend("onnxruntime", ro, expect=EXPECT)
    assert be.exported_now and Path(be.onnx_path).parent == tmp_path / "cache" / "quattro_ros" / "onnx"
    x, g = _inputs(3)
    np.testing.assert_allclose(be.predict(x, g), registry.create_backend("torch", ro).predict(x, g), atol=1e-5)
    again = registry.create_backend("onnxruntime", ro, expect=EXPECT)
    assert not again.exported_now and again.onnx_path == be.onnx_path
