"""Sensor stations in model-set files: ``station_names`` + ``station_positions``, every format, and bad values."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.io

from lpv_model_server.errors import ModelFileError
from lpv_model_server.io import load_model_set, load_stations, save_model_set

FORMATS = [("m.npz", {}), ("m.mat", {}), ("m.mat", {"mat_version": "7.3"})]
IDS = ["npz", "mat5", "mat73"]
STATIONS = {"s1": 3.48, "mid span": 8.7, "tip": 17.400000000000002}


@pytest.mark.parametrize(("name", "kw"), FORMATS, ids=IDS)
def test_round_trip(tmp_path: Path, make_set: Any, name: str, kw: dict[str, str]) -> None:
    ms = make_set()
    path = tmp_path / name
    save_model_set(ms, path, stations=STATIONS, **kw)
    assert load_stations(path) == STATIONS  # names, order and positions bit for bit
    assert load_model_set(path).a.tobytes() == ms.a.tobytes()  # the models are unaffected


@pytest.mark.parametrize(("name", "kw"), FORMATS, ids=IDS)
def test_absent_means_none(tmp_path: Path, make_set: Any, name: str, kw: dict[str, str]) -> None:
    path = tmp_path / name
    save_model_set(make_set(), path, **kw)
    assert load_stations(path) == {}


@pytest.mark.parametrize(("extra", "message"), [
    ({"station_names": np.array(["a", "b"])}, "'station_names' is present but 'station_positions' is not"),
    ({"station_positions": np.array([1.0])}, "'station_positions' is present but 'station_names' is not"),
    ({"station_names": np.array(["a", "b"]), "station_positions": np.array([1.0])}, "2 station names but 1"),
    ({"station_names": np.array(["a", "a"]), "station_positions": np.array([1.0, 2.0])}, "distinct"),
    ({"station_names": np.array(["a", ""]), "station_positions": np.array([1.0, 2.0])}, "non-empty"),
    ({"station_names": np.array(["a", "b"]), "station_positions": np.array([1.0, np.nan])}, r"b=nan"),
    ({"station_names": np.array(["a", "b"]), "station_positions": np.array([-1.0, 2.0])}, r"a=-1\.0"),
    ({"station_names": np.array(["a", "b"]), "station_positions": np.array(["1", "2"])}, "should be a numeric"),
    ({"station_names": np.array([1.0, 2.0]), "station_positions": np.array([1.0, 2.0])}, "should be text"),
])
def test_bad_stations_name_the_problem(npz_with: Any, make_set: Any, extra: dict[str, Any], message: str) -> None:
    path = npz_with(make_set(), **extra)
    with pytest.raises(ModelFileError, match=message) as info:
        load_stations(path)
    assert str(path) in str(info.value)


def test_matlab_written_stations_load(tmp_path: Path, make_set: Any) -> None:
    # As MATLAB writes them: a cell array of char and a row vector.
    path = tmp_path / "m.mat"
    save_model_set(make_set(), path)
    variables = scipy.io.loadmat(path)
    variables["station_names"] = np.array([["s1"], ["tip"]], dtype=object)
    variables["station_positions"] = np.array([[2.5, 12.0]])
    scipy.io.savemat(path, {k: v for k, v in variables.items() if not k.startswith("__")})
    assert load_stations(path) == {"s1": 2.5, "tip": 12.0}


@pytest.mark.parametrize("bad", [{"s1": float("nan")}, {"s1": -0.5}, {"": 1.0}])
def test_writer_refuses_bad_stations(tmp_path: Path, make_set: Any, bad: dict[str, float]) -> None:
    path = tmp_path / "m.npz"
    with pytest.raises(ValueError, match="station positions"):
        save_model_set(make_set(), path, stations=bad)
    assert not path.exists()
