"""Named records (``nodes.records.Record``): what ``record_path`` files hold, one array per field."""
import numpy as np
import pytest

from quattro_ros.nodes.records import Record


def test_fields_are_saved_by_name_scalars_as_columns_vectors_as_blocks(tmp_path):
    r = Record(2, {"t": 0, "X": 3, "u": 1, "flag": 0})
    for k in range(3):                                   # capacity 2: the oldest row is dropped
        r.append(t=0.1 * k, X=[k, k + 1, k + 2], u=np.nan if k == 1 else k, flag=k == 2)
    r.save(tmp_path / "r.npz", extra=np.arange(4))
    data = np.load(tmp_path / "r.npz")
    assert set(data.files) == {"t", "X", "u", "flag", "extra", "dropped"}
    assert data["t"].tolist() == pytest.approx([0.1, 0.2])
    assert data["X"].tolist() == [[1, 2, 3], [2, 3, 4]]
    assert data["u"].shape == (2, 1) and np.isnan(data["u"][0, 0]) and data["u"][1, 0] == 2
    assert data["flag"].tolist() == [0.0, 1.0] and int(data["dropped"]) == 1
    assert data["extra"].tolist() == [0, 1, 2, 3]


def test_a_row_must_name_every_field_and_no_other():
    r = Record(4, {"t": 0, "x": 2})
    with pytest.raises(KeyError):
        r.append(t=0.0)
    with pytest.raises(KeyError):
        r.append(t=0.0, x=[0, 0], y=1.0)
    assert len(r.rows) == 0
