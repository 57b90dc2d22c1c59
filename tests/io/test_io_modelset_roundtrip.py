"""Model-set files: round trips of every format and stack order, MATLAB-written files, stack-order rules."""

from __future__ import annotations

import struct
import tempfile
from pathlib import Path
from typing import Any

import h5py
import hypothesis.extra.numpy as hnp
import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lpv_model_server import ModelSet
from lpv_model_server.io import load_model_set, model_set_hash, save_model_set
from lpv_model_server.io.npz_container import write_npz

FORMATS = [
    ("m.npz", {}), ("m.npz", {"stack_axis": "last"}),
    ("m.mat", {}), ("m.mat", {"stack_axis": "first"}),
    ("m.mat", {"mat_version": "7.3"}), ("m.mat", {"mat_version": "7.3", "stack_axis": "first"}),
]
IDS = ["npz-first", "npz-last", "mat5-last", "mat5-first", "mat73-last", "mat73-first"]


def assert_same(a: ModelSet, b: ModelSet) -> None:
    for key in ("a", "b", "c", "d", "e"):
        x, y = getattr(a, key), getattr(b, key)
        assert x.shape == y.shape, key
        assert x.tobytes() == y.tobytes(), key  # bit for bit
    assert a.parameter.tobytes() == b.parameter.tobytes()
    for key in ("state_names", "input_names", "disturbance_names", "output_names"):
        assert getattr(a[0], key) == getattr(b[0], key), key
    assert a.rigid_states == b.rigid_states
    assert a.parameter_name == b.parameter_name


@pytest.mark.parametrize(("name", "kw"), FORMATS, ids=IDS)
def test_round_trip_bit_for_bit(tmp_path: Path, make_set: Any, name: str, kw: dict[str, str]) -> None:
    ms = make_set(p=6, n=5, nu=2, nw=2, ny=3, rigid=(1, 3))
    path = tmp_path / name
    save_model_set(ms, path, **kw)  # type: ignore[arg-type]
    back = load_model_set(path)
    assert_same(ms, back)
    assert model_set_hash(back) == model_set_hash(ms)
    assert [p.name for p in tmp_path.iterdir()] == [name]  # no temporary file left behind


@pytest.mark.parametrize(("name", "kw"), FORMATS, ids=IDS)
def test_round_trip_without_disturbance_and_single_point(tmp_path: Path, make_set: Any, name: str,
                                                         kw: dict[str, str]) -> None:
    ms = make_set(p=1, n=3, nu=1, nw=0, ny=1, rigid=())
    save_model_set(ms, tmp_path / name, **kw)  # type: ignore[arg-type]
    back = load_model_set(tmp_path / name)
    assert_same(ms, back)
    assert back[0].n_disturbances == 0


def test_mat_stack_order_in_file(tmp_path: Path, make_set: Any) -> None:
    ms = make_set(p=7, n=4, nu=2, nw=1, ny=3)
    save_model_set(ms, tmp_path / "v5.mat")
    raw = scipy.io.loadmat(tmp_path / "v5.mat")
    assert raw["A"].shape == (4, 4, 7)  # MATLAB's ss-array order: grid index last
    assert np.array_equal(raw["A"][:, :, 2], ms.a[2])
    assert raw["mach"].shape == (1, 7)
    assert raw["rigid_states"].tolist() == [[1.0, 2.0]]  # 1-based in .mat
    assert str(raw["stack_axis"][0]) == "last"


def test_v73_file_is_matlab_shaped(tmp_path: Path, make_set: Any) -> None:
    ms = make_set(p=7, n=4, nu=2, nw=1, ny=3)
    path = tmp_path / "v73.mat"
    save_model_set(ms, path, mat_version="7.3")
    head = path.read_bytes()[:520]
    assert head.startswith(b"MATLAB 7.3 MAT-file")
    assert head[124:128] == b"\x00\x02IM"
    assert head[512:520] == b"\x89HDF\r\n\x1a\n"
    with h5py.File(path, "r") as f:
        assert f.userblock_size == 512
        assert f["A"].shape == (7, 4, 4)  # HDF5 sees MATLAB's n x n x p column-major array reversed
        assert f["A"].attrs["MATLAB_class"] == b"double"
        # element (i, j, k) of the MATLAB array is h5[k, j, i]
        assert f["A"][2, 1, 3] == ms.a[2][3, 1]
        assert f["mach"].shape == (7, 1)
        assert f["state_names"].attrs["MATLAB_class"] == b"cell"
        first = f[f["state_names"][0, 0]]
        assert first.attrs["MATLAB_class"] == b"char"
        assert first.attrs["MATLAB_int_decode"] == 2
        assert bytes(first[:, 0].astype("<u2").tobytes()).decode("utf-16-le") == "state 0"


def _h5_char(group: h5py.Group, name: str, text: str) -> h5py.Dataset:
    ds = group.create_dataset(name, data=np.array([ord(c) for c in text], dtype=np.uint16)[:, None])
    ds.attrs["MATLAB_class"] = np.bytes_("char")
    ds.attrs["MATLAB_int_decode"] = np.int32(2)
    return ds


def _matlab_v73(path: Path, variables: dict[str, Any]) -> None:
    """Write a v7.3 file the way MATLAB does, independently of the library's writer."""
    with h5py.File(path, "w", userblock_size=512) as f:
        refs = f.create_group("#refs#")
        for name, value in variables.items():
            if isinstance(value, list):
                data = np.empty((len(value), 1), dtype=h5py.ref_dtype)
                for k, s in enumerate(value):
                    data[k, 0] = _h5_char(refs, f"{name}{k}", s).ref
                f.create_dataset(name, data=data).attrs["MATLAB_class"] = np.bytes_("cell")
            elif isinstance(value, str):
                _h5_char(f, name, value)
            else:
                arr = np.atleast_2d(np.asarray(value, dtype=np.float64))
                # column-major MATLAB array -> HDF5 dataset with the dimensions reversed
                f.create_dataset(name, data=arr.T.copy()).attrs["MATLAB_class"] = np.bytes_("double")
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jun  5 10:00:00 2017 HDF5 schema 1.00 ."
    with open(path, "r+b") as fh:
        fh.write(header.ljust(116, b" ") + b"\x00" * 8 + struct.pack("<H", 0x0200) + b"IM")


def test_v73_written_as_matlab_would_loads(tmp_path: Path, rng: np.random.Generator) -> None:
    p, n, nu, ny = 6, 5, 2, 3
    a = rng.normal(size=(n, n, p))  # MATLAB: A(:, :, k) is the k-th model
    b, c = rng.normal(size=(n, nu, p)), rng.normal(size=(ny, n, p))
    mach = np.linspace(0.5, 0.88, p)
    path = tmp_path / "from_matlab.mat"
    _matlab_v73(path, {"A": a, "B": b, "C": c, "mach": mach[None, :], "rigid_states": np.array([[1.0, 2.0]]),
                       "output_names": ["tip bend", "tip twist", "alpha"], "input_names": ["elevator", "flap"]})
    ms = load_model_set(path)
    assert len(ms) == p
    for k in range(p):
        assert np.array_equal(ms[k].a, a[:, :, k])
        assert np.array_equal(ms[k].b, b[:, :, k])
        assert np.array_equal(ms[k].c, c[:, :, k])
    assert np.array_equal(ms.d, np.zeros((p, ny, nu)))
    assert ms.parameter.tolist() == mach.tolist()
    assert ms.rigid_states == (0, 1)
    assert ms[0].output_names == ("tip bend", "tip twist", "alpha")
    assert ms[0].input_names == ("elevator", "flap")


def test_v5_written_as_matlab_would_loads(tmp_path: Path, rng: np.random.Generator) -> None:
    p, n, nu, ny = 4, 3, 1, 2
    a, b, c = rng.normal(size=(n, n, p)), rng.normal(size=(n, nu, p)), rng.normal(size=(ny, n, p))
    names = np.empty((1, ny), dtype=object)
    names[0, 0], names[0, 1] = "q", "alpha"
    scipy.io.savemat(tmp_path / "m.mat", {"A": a, "B": b, "C": c, "mach": np.linspace(0.5, 0.8, p),
                                          "output_names": names, "rigid_states": np.array([2.0, 3.0])})
    ms = load_model_set(tmp_path / "m.mat")
    assert np.array_equal(ms.a[3], a[:, :, 3])
    assert ms[0].output_names == ("q", "alpha")
    assert ms.rigid_states == (1, 2)


def test_v5_index_base_zero(tmp_path: Path, rng: np.random.Generator) -> None:
    a = rng.normal(size=(3, 3, 2))
    scipy.io.savemat(tmp_path / "m.mat", {"A": a, "B": a[:, :1], "C": a[:1], "mach": [0.5, 0.6],
                                          "rigid_states": [0.0], "index_base": 0.0})
    assert load_model_set(tmp_path / "m.mat").rigid_states == (0,)


def test_matlab_1_by_p_ss_array_four_dimensional(tmp_path: Path, rng: np.random.Generator) -> None:
    a = rng.normal(size=(3, 3, 1, 4))  # sys of size [ny nu 1 p]: A is n x n x 1 x p
    scipy.io.savemat(tmp_path / "m.mat", {"A": a, "B": rng.normal(size=(3, 1, 1, 4)),
                                          "C": rng.normal(size=(2, 3, 1, 4)), "mach": np.arange(4) / 10 + 0.5})
    ms = load_model_set(tmp_path / "m.mat")
    assert np.array_equal(ms.a[2], a[:, :, 0, 2])


def _square_set(rng: np.random.Generator, p: int) -> ModelSet:
    # p == n == nu == ny: both stack orders fit every array; the ambiguous case
    return ModelSet.from_arrays(np.arange(p) / 10 + 0.5, rng.normal(size=(p, p, p)), rng.normal(size=(p, p, p)),
                                rng.normal(size=(p, p, p)))


@pytest.mark.parametrize(("name", "kw"), FORMATS, ids=IDS)
def test_ambiguous_shapes_resolved_by_recorded_stack_axis(tmp_path: Path, rng: np.random.Generator, name: str,
                                                          kw: dict[str, str]) -> None:
    ms = _square_set(rng, 3)
    save_model_set(ms, tmp_path / name, **kw)  # type: ignore[arg-type]
    assert_same(ms, load_model_set(tmp_path / name))


def test_ambiguous_shapes_without_stack_axis_use_format_default_or_argument(tmp_path: Path,
                                                                             rng: np.random.Generator) -> None:
    ms = _square_set(rng, 3)
    last = {k: np.moveaxis(getattr(ms, k.lower()), 0, 2) for k in ("A", "B", "C")}
    with open(tmp_path / "m.npz", "wb") as fh:
        write_npz(fh, {**last, "mach": ms.parameter})
    default = load_model_set(tmp_path / "m.npz")  # .npz default: grid index first
    assert np.array_equal(default.a, last["A"])
    assert not np.array_equal(default.a, ms.a)
    assert np.array_equal(load_model_set(tmp_path / "m.npz", stack_axis="last").a, ms.a)
    scipy.io.savemat(tmp_path / "m.mat", {**last, "mach": ms.parameter})
    assert np.array_equal(load_model_set(tmp_path / "m.mat").a, ms.a)  # .mat default: grid index last
    assert np.array_equal(load_model_set(tmp_path / "m.mat", stack_axis="first").a, last["A"])


def test_unambiguous_order_inferred_from_shapes(tmp_path: Path, make_set: Any) -> None:
    ms = make_set(p=4, n=4, nu=2, nw=1, ny=3)  # p == n but nu, ny differ: only one order fits
    last = {k: np.moveaxis(getattr(ms, k.lower()), 0, 2) for k in ("A", "B", "C", "D", "E")}
    with open(tmp_path / "m.npz", "wb") as fh:
        write_npz(fh, {**last, "mach": ms.parameter})
    assert np.array_equal(load_model_set(tmp_path / "m.npz").a, ms.a)
    first = {k: getattr(ms, k.lower()) for k in ("A", "B", "C", "D", "E")}
    scipy.io.savemat(tmp_path / "m.mat", {**first, "mach": ms.parameter})
    assert np.array_equal(load_model_set(tmp_path / "m.mat").b, ms.b)


def test_writer_is_atomic_for_model_sets(tmp_path: Path, make_set: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from lpv_model_server.io import modelset_files

    path = tmp_path / "m.npz"
    old = make_set(p=2)
    save_model_set(old, path)
    before = path.read_bytes()

    def failing(fh: Any, arrays: Any) -> None:
        fh.write(b"PK\x03\x04 partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(modelset_files, "write_npz", failing)
    with pytest.raises(OSError, match="No space left"):
        save_model_set(make_set(p=3), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]


_TEXT = st.text(st.characters(max_codepoint=0xFFFF, exclude_categories=("Cs", "Cc")), max_size=6)
_FLOATS = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def model_sets(draw: st.DrawFn) -> ModelSet:
    p, n, nu, nw, ny = (draw(st.integers(lo, hi)) for lo, hi in ((1, 4), (1, 4), (1, 3), (0, 2), (1, 3)))
    mach = sorted(draw(st.lists(st.floats(-10, 10, allow_nan=False), min_size=p, max_size=p, unique=True)))

    def arr(*shape: int) -> Any:
        return draw(hnp.arrays(np.float64, shape, elements=_FLOATS))

    def names(k: int) -> list[str]:
        return draw(st.lists(_TEXT, min_size=k, max_size=k))

    rigid = draw(st.lists(st.integers(0, n - 1), unique=True, max_size=n))
    return ModelSet.from_arrays(mach, arr(p, n, n), arr(p, n, nu), arr(p, ny, n), arr(p, ny, nu),
                                arr(p, n, nw) if nw else None, rigid_states=rigid, state_names=names(n),
                                input_names=names(nu), disturbance_names=names(nw), output_names=names(ny))


@pytest.mark.parametrize(("name", "kw"), FORMATS, ids=IDS)
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ms=model_sets())
def test_round_trip_property(name: str, kw: dict[str, str], ms: ModelSet) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        save_model_set(ms, path, **kw)  # type: ignore[arg-type]
        assert_same(ms, load_model_set(path))
