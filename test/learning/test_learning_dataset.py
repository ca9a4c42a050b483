import numpy as np
import pytest

from quattro_ros.learning.dataset import DatasetError, load_dataset, load_datasets, split_by_start


def test_inputs_and_targets(synthetic):
    path, a = synthetic(T=12, n=4, m=1)
    ds = load_dataset(path, prompt_len=3, system="cartpole")
    assert ds.x_err.shape == (120, 13, 4) and ds.prompt.shape == (120, 3, 5) and ds.target.shape == (120, 9, 5)
    np.testing.assert_allclose(ds.x_err, (a["X"] - a["ref"]).astype(np.float32), atol=1e-6)
    i = 17
    np.testing.assert_allclose(ds.prompt[i, 0, 0], a["k"][i, 9, 0], rtol=1e-6)      # step T-p
    np.testing.assert_allclose(ds.prompt[i, 2, 1:], a["K"][i, 11, 0], rtol=1e-6)    # step T-1, K row-major
    np.testing.assert_allclose(ds.target[i, 0, 0], a["k"][i, 0, 0], rtol=1e-6)      # step 0
    assert ds.meta["system"] == "cartpole"
    with pytest.raises(DatasetError, match="quadrotor"):
        load_dataset(path, prompt_len=3, system="quadrotor")


def test_quadrotor_token_layout(synthetic):
    path, a = synthetic(T=6, n=12, m=4, n_starts=2, per_start=3, system="quadrotor")
    ds = load_dataset(path, prompt_len=1)
    assert ds.token_dim == 52 and ds.prompt.shape == (6, 1, 52)
    np.testing.assert_allclose(ds.target[0, 2, 4:16], a["K"][0, 2, 0], rtol=1e-6)
    np.testing.assert_allclose(ds.target[0, 2, 16:28], a["K"][0, 2, 1], rtol=1e-6)


def test_several_files_concatenate_with_their_own_starts(synthetic):
    base, a = synthetic(name="base.npz", n_starts=6, per_start=20, T=12)
    dagger, b = synthetic(name="dagger.npz", n_starts=4, per_start=10, T=12, seed=1)
    ds = load_datasets([base, dagger], prompt_len=3, system="cartpole")
    assert len(ds) == 160 and ds.meta["samples"] == 160 and ds.meta["system"] == "cartpole"
    assert [f["path"] for f in ds.meta["files"]] == [str(base), str(dagger)]
    # The second file's start 0 is not the first file's: ids are offset, so a split keeps episodes whole.
    np.testing.assert_array_equal(np.unique(ds.start_id), np.arange(10))
    np.testing.assert_allclose(ds.x_err[120:], (b["X"] - b["ref"]).astype(np.float32), atol=1e-6)
    one = load_datasets([base], prompt_len=3)
    assert len(one) == 120 and one.meta == load_dataset(base, prompt_len=3).meta
    assert len(load_datasets([base, dagger], prompt_len=3, max_samples=50)) == 50
    other, _ = synthetic(name="other.npz", T=10)
    with pytest.raises(DatasetError, match="horizon=10"):
        load_datasets([base, other], prompt_len=3)
    with pytest.raises(DatasetError, match="no data file"):
        load_datasets([], prompt_len=3)


def test_split_by_start_is_disjoint_and_deterministic():
    start = np.repeat(np.arange(20), 7)
    tr, va = split_by_start(start, 0.2, seed=5)
    assert set(start[tr]).isdisjoint(set(start[va]))
    assert len(set(start[va])) == 4 and len(tr) + len(va) == len(start)
    tr2, va2 = split_by_start(start, 0.2, seed=5)
    assert np.array_equal(va, va2)
    _, va3 = split_by_start(start, 0.2, seed=6)
    assert not np.array_equal(va, va3)
    _, va0 = split_by_start(start, 0.0)
    assert len(va0) == 0


def test_max_samples_and_errors(synthetic, tmp_path):
    path, _ = synthetic()
    assert len(load_dataset(path, 3, max_samples=25, seed=1)) == 25
    with pytest.raises(DatasetError, match="no data file"):
        load_dataset(tmp_path / "missing.npz", 3)
    with pytest.raises(DatasetError, match="prompt length"):
        load_dataset(path, 12)
    bad = tmp_path / "bad.npz"
    np.savez_compressed(bad, X=np.zeros((2, 5, 4), np.float32))
    with pytest.raises(DatasetError, match="lacks arrays"):
        load_dataset(bad, 1)
