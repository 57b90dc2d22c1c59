"""Mode names in model-set files: the optional ``mode_names`` variable, every format, and bad values."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lpv_model_server.errors import ModelFileError
from lpv_model_server.io import (
    FlutterPoint,
    load_flutter_points,
    load_mode_names,
    load_model_set,
    load_point_mode_names,
    save_model_set,
)
from lpv_model_server.io.npz_container import write_npz
from lpv_model_server.modal import modal_form

FORMATS = [("m.npz", {}), ("m.mat", {}), ("m.mat", {"mat_version": "7.3"})]
IDS = ["npz", "mat5", "mat73"]


def _names(ms: Any) -> list[str]:
    n = modal_form(ms[0], rigid_states=ms.rigid_states).n_modes
    return [f"bending {k + 1}" if k % 2 else f"torsion {k + 1}" for k in range(n)]


@pytest.mark.parametrize(("name", "kw"), FORMATS, ids=IDS)
def test_round_trip(tmp_path: Path, make_set: Any, name: str, kw: dict[str, str]) -> None:
    ms = make_set()
    names = _names(ms)
    path = tmp_path / name
    save_model_set(ms, path, mode_names=names, **kw)
    assert load_mode_names(path) == tuple(names)
    assert load_model_set(path).a.tobytes() == ms.a.tobytes()


@pytest.mark.parametrize(("name", "kw"), FORMATS, ids=IDS)
def test_absent_means_none(tmp_path: Path, make_set: Any, name: str, kw: dict[str, str]) -> None:
    path = tmp_path / name
    save_model_set(make_set(), path, **kw)
    assert load_mode_names(path) == ()


@pytest.mark.parametrize(("change", "message"), [
    (lambda n: n[:-1], r"mode names but the first model has \d+ aeroelastic modes"),
    (lambda n: [n[0], *n[:-1]], "distinct"),
    (lambda n: ["", *n[1:]], "non-empty"),
    (lambda n: ["x" * 65, *n[1:]], "at most 64 characters"),
    (lambda n: np.arange(len(n), dtype=float), "should be text"),
])
def test_bad_mode_names_name_the_problem(tmp_path: Path, make_set: Any, change: Any, message: str) -> None:
    ms = make_set()
    base = tmp_path / "base.npz"
    save_model_set(ms, base)
    with np.load(base) as z:
        arrays = {k: z[k] for k in z.files}
    bad = change(_names(ms))
    arrays["mode_names"] = bad if isinstance(bad, np.ndarray) else np.array(bad, dtype=np.str_)
    path = tmp_path / "bad.npz"
    with open(path, "wb") as fh:
        write_npz(fh, arrays)
    with pytest.raises(ModelFileError, match=message) as info:
        load_mode_names(path)
    assert str(path) in str(info.value)


def test_writer_refuses_repeated_names(tmp_path: Path, make_set: Any) -> None:
    path = tmp_path / "m.npz"
    with pytest.raises(ValueError, match="distinct"):
        save_model_set(make_set(), path, mode_names=["a", "a"])
    assert not path.exists()


def _point_names(ms: Any) -> list[list[str]]:
    """Per-point names: the first point's, rotated by the point number (each point has its own order)."""
    base = _names(ms)
    return [base[i % len(base):] + base[:i % len(base)] for i in range(len(ms))]


@pytest.mark.parametrize(("name", "kw"), FORMATS, ids=IDS)
def test_point_names_and_flutter_points_round_trip(tmp_path: Path, make_set: Any, name: str,
                                                   kw: dict[str, str]) -> None:
    ms = make_set()
    rows = _point_names(ms)
    flutter = {9000.0: FlutterPoint(0.71, 0.705), 11000.0: FlutterPoint(None, 0.77), 13000.0: FlutterPoint(0.84, None)}
    path = tmp_path / name
    save_model_set(ms, path, mode_names=rows[0], point_mode_names=rows, flutter=flutter, **kw)
    assert load_point_mode_names(path) == tuple(tuple(r) for r in rows)
    assert load_flutter_points(path) == flutter
    # without them: no rows, or the first point's only; no flutter points
    plain, first = tmp_path / f"plain{path.suffix}", tmp_path / f"first{path.suffix}"
    save_model_set(ms, plain, **kw)
    save_model_set(ms, first, mode_names=rows[0], **kw)
    assert load_point_mode_names(plain) == () and load_flutter_points(plain) == {}
    assert load_point_mode_names(first) == (tuple(rows[0]),)


@pytest.mark.parametrize(("change", "message"), [
    (lambda rows: rows[:-1], r"holds \d+ names but the file has 5 models of \d+ aeroelastic modes"),
    (lambda rows: [[rows[0][0]] * len(rows[0]), *rows[1:]], r"point_mode_names \(model 0\).*repeated"),
    (lambda rows: [rows[1], *rows[1:]], "differ from its 'mode_names'"),
])
def test_bad_point_names_name_the_problem(npz_with: Any, make_set: Any, change: Any, message: str) -> None:
    ms = make_set()
    rows = _point_names(ms)
    flat = np.array([n for row in change(rows) for n in row], dtype=np.str_)
    path = npz_with(ms, mode_names=np.array(rows[0], dtype=np.str_), point_mode_names=flat)
    with pytest.raises(ModelFileError, match=message) as info:
        load_point_mode_names(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(("arrays", "message"), [
    ({"flutter_altitude": [9000.0], "pk_flutter_mach": [0.7]}, r"\['flutter_altitude', 'pk_flutter_mach'\] are "
                                                              r"present but not \['ss_flutter_mach'\]"),
    ({"flutter_altitude": [9000.0, 10000.0], "pk_flutter_mach": [0.7], "ss_flutter_mach": [0.7]},
     "2 flutter altitudes but 1 p-k and 1 state-space"),
    ({"flutter_altitude": [10000.0, 9000.0], "pk_flutter_mach": [0.7, 0.7], "ss_flutter_mach": [0.7, 0.7]},
     "strictly increasing"),
    ({"flutter_altitude": [9000.0], "pk_flutter_mach": [-0.7], "ss_flutter_mach": [0.7]},
     "'pk_flutter_mach' must hold finite numbers > 0 or NaN"),
    ({"flutter_altitude": [9000.0], "pk_flutter_mach": [0.7], "ss_flutter_mach": [np.inf]},
     "'ss_flutter_mach' must hold finite numbers > 0 or NaN"),
])
def test_bad_flutter_points_name_the_problem(npz_with: Any, make_set: Any, arrays: dict[str, Any],
                                             message: str) -> None:
    path = npz_with(make_set(), **{k: np.array(v, dtype=float) for k, v in arrays.items()})
    with pytest.raises(ModelFileError, match=message) as info:
        load_flutter_points(path)
    assert str(path) in str(info.value)
