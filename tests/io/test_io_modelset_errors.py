"""Every way a model-set file can be bad gets its own clear ModelFileError naming the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import scipy.io

from lpv_model_server import ModelFileError
from lpv_model_server.io import load_model_set, save_model_set
from lpv_model_server.io.npz_container import write_npz


def _npz(path: Path, **arrays: Any) -> Path:
    with open(path, "wb") as fh:
        write_npz(fh, {k: np.asarray(v) for k, v in arrays.items()})
    return path


def _good(rng: np.random.Generator, p: int = 4, n: int = 3) -> dict[str, Any]:
    return {"A": rng.normal(size=(p, n, n)), "B": rng.normal(size=(p, n, 2)), "C": rng.normal(size=(p, 2, n)),
            "mach": np.linspace(0.5, 0.8, p)}


def _raises(path: Path, match: str, **kw: Any) -> ModelFileError:
    with pytest.raises(ModelFileError, match=match) as info:
        load_model_set(path, **kw)
    assert info.value.path == str(path)
    assert str(path) in str(info.value)
    return info.value


def test_good_file_loads(tmp_path: Path, rng: np.random.Generator) -> None:
    assert len(load_model_set(_npz(tmp_path / "ok.npz", **_good(rng)))) == 4


@pytest.mark.parametrize("name", ["none.npz", "none.mat"])
def test_missing_file(tmp_path: Path, name: str) -> None:
    _raises(tmp_path / name, "does not exist")


def test_directory(tmp_path: Path) -> None:
    (tmp_path / "d.npz").mkdir()
    _raises(tmp_path / "d.npz", "is a directory")


@pytest.mark.parametrize("name", ["e.npz", "e.mat"])
def test_empty_file(tmp_path: Path, name: str) -> None:
    (tmp_path / name).write_bytes(b"")
    _raises(tmp_path / name, r"empty \(0 bytes\)")


def test_unsupported_suffix(tmp_path: Path) -> None:
    (tmp_path / "m.csv").write_text("1,2\n")
    _raises(tmp_path / "m.csv", "unsupported model-set file type '.csv'")


def test_npz_not_a_zip(tmp_path: Path) -> None:
    (tmp_path / "m.npz").write_text("A = [1 2; 3 4]\n")
    _raises(tmp_path / "m.npz", "not a zip archive")


def test_npz_that_is_a_single_npy(tmp_path: Path) -> None:
    np.save(tmp_path / "m.npy", np.eye(2))
    (tmp_path / "m.npy").rename(tmp_path / "m.npz")
    _raises(tmp_path / "m.npz", "not a zip archive")


@pytest.mark.parametrize("keep", [0.3, 0.9, 0.999])
def test_npz_truncated(tmp_path: Path, rng: np.random.Generator, keep: float) -> None:
    raw = _npz(tmp_path / "full.npz", **_good(rng)).read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: int(len(raw) * keep)])
    _raises(tmp_path / "cut.npz", "truncated or corrupt")


def test_npz_object_array_is_refused_not_unpickled(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    np.savez(tmp_path / "m.npz", **good, state_names=np.array(["a", 1, None], dtype=object))
    err = _raises(tmp_path / "m.npz", "'state_names'.*Python objects.*never done")
    assert "unpickling" in err.problem


@pytest.mark.parametrize("key", ["A", "B", "C", "mach"])
def test_missing_required_key(tmp_path: Path, rng: np.random.Generator, key: str) -> None:
    good = _good(rng)
    del good[key]
    _raises(_npz(tmp_path / "m.npz", **good), f"missing required variable '{key}'")


def test_wrong_dims_single_matrix_for_many_points(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["A"] = good["A"][0]
    _raises(_npz(tmp_path / "m.npz", **good), r"'A' has shape \(3, 3\): a single matrix, but 'mach' has 4")


def test_wrong_dims_vector(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["C"] = np.ones(4)
    _raises(_npz(tmp_path / "m.npz", **good), r"'C' has shape \(4,\): 1 dimension")


def test_wrong_dims_rows(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["B"] = rng.normal(size=(4, 2, 2))
    _raises(_npz(tmp_path / "m.npz", **good), "B has 2 rows but A has n = 3 states")


def test_not_square(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["A"] = rng.normal(size=(4, 3, 2))
    _raises(_npz(tmp_path / "m.npz", **good), "not square")


def test_inconsistent_p(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["C"] = good["C"][:3]
    _raises(_npz(tmp_path / "m.npz", **good), "C holds 3 models but 'mach' has 4 values")


def test_inconsistent_p_in_mat(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    scipy.io.savemat(tmp_path / "m.mat", {"A": np.moveaxis(good["A"], 0, 2), "B": np.moveaxis(good["B"], 0, 2),
                                          "C": np.moveaxis(good["C"], 0, 2), "mach": good["mach"][:3]})
    _raises(tmp_path / "m.mat", "A holds 4 models but 'mach' has 3 values.*grid index last")


@pytest.mark.parametrize(("bad", "text"), [(np.nan, "nan"), (np.inf, "inf"), (-np.inf, "-inf")])
def test_non_finite_names_array_and_grid_point(tmp_path: Path, rng: np.random.Generator, bad: float,
                                               text: str) -> None:
    good = _good(rng)
    good["B"][2, 1, 0] = bad
    err = _raises(_npz(tmp_path / "m.npz", **good), "B at grid point 2")
    assert f"non-finite entry {text} at row 1, column 0" in err.problem
    assert "mach = 0.7" in err.problem


def test_non_finite_in_v73(tmp_path: Path, rng: np.random.Generator) -> None:
    from lpv_model_server import ModelSet
    ms = ModelSet.from_arrays(np.linspace(0.5, 0.8, 3), rng.normal(size=(3, 2, 2)), np.ones((3, 2, 1)),
                              np.ones((3, 1, 2)))
    path = tmp_path / "m.mat"
    save_model_set(ms, path, mat_version="7.3")
    with h5py.File(path, "r+") as f:
        data = f["A"][...]
        data[1, 0, 1] = np.nan  # HDF5 (k, j, i) is MATLAB A(i+1, j+1, k+1)
        f["A"][...] = data
    _raises(path, "A at grid point 1 .*non-finite entry nan at row 1, column 0")


def test_non_finite_mach(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["mach"][1] = np.nan
    _raises(_npz(tmp_path / "m.npz", **good), "'mach' has a non-finite value nan at grid point 1")


def test_non_monotonic_mach(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["mach"] = np.array([0.5, 0.7, 0.6, 0.8])
    _raises(_npz(tmp_path / "m.npz", **good), r"not strictly increasing: grid point 2 \(0.6\) does not exceed")


def test_repeated_mach(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["mach"] = np.array([0.5, 0.6, 0.6, 0.8])
    _raises(_npz(tmp_path / "m.npz", **good), "not strictly increasing")


def test_mach_not_a_vector(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["mach"] = np.ones((2, 2))
    _raises(_npz(tmp_path / "m.npz", **good), "'mach' has shape \\(2, 2\\) but should be a vector")


def test_complex_refused(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["A"] = good["A"] + 1j
    _raises(_npz(tmp_path / "m.npz", **good), "'A' is complex")


def test_text_where_numbers_expected(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _good(rng)
    good["mach"] = np.array(["fast", "faster"])
    _raises(_npz(tmp_path / "m.npz", **good), "'mach' is text but should be a numeric array")


def test_wrong_number_of_names(tmp_path: Path, rng: np.random.Generator) -> None:
    _raises(_npz(tmp_path / "m.npz", **_good(rng), output_names=np.array(["a", "b", "c"])),
            "'output_names' has 3 names but the models have 2 outputs")


def test_numeric_names_refused(tmp_path: Path, rng: np.random.Generator) -> None:
    _raises(_npz(tmp_path / "m.npz", **_good(rng), state_names=np.arange(3)), "'state_names' is numeric")


@pytest.mark.parametrize(("value", "match"), [([3], "holds 3, outside 0..2"), ([0.5], "non-integer"),
                                              ([1, 1], "repeats an index")])
def test_bad_rigid_states(tmp_path: Path, rng: np.random.Generator, value: list[float], match: str) -> None:
    _raises(_npz(tmp_path / "m.npz", **_good(rng), rigid_states=np.array(value)), match)


def test_zero_rigid_index_in_mat_is_explained(tmp_path: Path, rng: np.random.Generator) -> None:
    good = {k: np.moveaxis(v, 0, 2) if v.ndim == 3 else v for k, v in _good(rng).items()}
    scipy.io.savemat(tmp_path / "m.mat", {**good, "rigid_states": [0.0, 1.0]})
    _raises(tmp_path / "m.mat", "holds 0, outside 1..3 \\(1-based, MATLAB's convention")


def test_bad_stack_axis_variable(tmp_path: Path, rng: np.random.Generator) -> None:
    _raises(_npz(tmp_path / "m.npz", **_good(rng), stack_axis=np.array("middle")),
            "'stack_axis' is 'middle' but should be 'first' or 'last'")


def test_explicit_stack_axis_that_does_not_fit(tmp_path: Path, rng: np.random.Generator) -> None:
    _raises(_npz(tmp_path / "m.npz", **_good(rng)), "grid index last", stack_axis="last")


def test_mat_not_a_mat_file(tmp_path: Path) -> None:
    (tmp_path / "m.mat").write_bytes(b"this is not a MATLAB file at all" * 10)
    _raises(tmp_path / "m.mat", "not a MAT-file")


def test_mat_header_only_partial(tmp_path: Path) -> None:
    (tmp_path / "m.mat").write_bytes(b"MATLAB 5.0 MAT-file, Platform")
    _raises(tmp_path / "m.mat", "truncated MAT-file: only 29 bytes")


@pytest.mark.parametrize("keep", [0.5, 0.95])
def test_mat_v5_truncated(tmp_path: Path, rng: np.random.Generator, keep: float) -> None:
    good = {k: np.moveaxis(v, 0, 2) if v.ndim == 3 else v for k, v in _good(rng).items()}
    scipy.io.savemat(tmp_path / "full.mat", good)
    raw = (tmp_path / "full.mat").read_bytes()
    (tmp_path / "cut.mat").write_bytes(raw[: int(len(raw) * keep)])
    _raises(tmp_path / "cut.mat", "truncated MAT v5 file: data element .* needs")


@pytest.mark.parametrize("keep", [0.3, 0.8])
def test_mat_v73_truncated(tmp_path: Path, make_set: Any, keep: float) -> None:
    save_model_set(make_set(p=8, n=6), tmp_path / "full.mat", mat_version="7.3")
    raw = (tmp_path / "full.mat").read_bytes()
    (tmp_path / "cut.mat").write_bytes(raw[: int(len(raw) * keep)])
    _raises(tmp_path / "cut.mat", "(truncated|corrupt) MAT v7.3")


def test_mat_v73_header_without_hdf5(tmp_path: Path, make_set: Any) -> None:
    save_model_set(make_set(p=2), tmp_path / "full.mat", mat_version="7.3")
    (tmp_path / "cut.mat").write_bytes((tmp_path / "full.mat").read_bytes()[:400])
    _raises(tmp_path / "cut.mat", "header says v7.3 but no HDF5")


def test_mat_v5_cell_with_numbers(tmp_path: Path, rng: np.random.Generator) -> None:
    good = {k: np.moveaxis(v, 0, 2) if v.ndim == 3 else v for k, v in _good(rng).items()}
    cell = np.empty((1, 2), dtype=object)
    cell[0, 0], cell[0, 1] = "y", np.array([1.0])
    scipy.io.savemat(tmp_path / "m.mat", {**good, "output_names": cell})
    _raises(tmp_path / "m.mat", "'output_names' is a cell array whose element 1 is not a character vector")


def test_mat_v5_struct_refused(tmp_path: Path, rng: np.random.Generator) -> None:
    good = {k: np.moveaxis(v, 0, 2) if v.ndim == 3 else v for k, v in _good(rng).items()}
    scipy.io.savemat(tmp_path / "m.mat", {**good, "A": {"value": good["A"]}})
    _raises(tmp_path / "m.mat", "'A' is a MATLAB struct")


def test_mat_v73_matlab_string_object_refused(tmp_path: Path, make_set: Any) -> None:
    path = tmp_path / "m.mat"
    save_model_set(make_set(p=2), path, mat_version="7.3")
    with h5py.File(path, "r+") as f:
        del f["state_names"]
        ds = f.create_dataset("state_names", data=np.zeros((6, 1), dtype=np.uint32))
        ds.attrs["MATLAB_class"] = np.bytes_("string")
        ds.attrs["MATLAB_object_decode"] = np.int32(3)
    _raises(path, "'state_names' is a MATLAB string.*cellstr")


def test_unknown_stack_axis_argument(tmp_path: Path, rng: np.random.Generator) -> None:
    with pytest.raises(ValueError, match="stack_axis"):
        load_model_set(_npz(tmp_path / "m.npz", **_good(rng)), stack_axis="middle")  # type: ignore[arg-type]


def test_save_unsupported_suffix_and_missing_directory(tmp_path: Path, make_set: Any) -> None:
    with pytest.raises(ModelFileError, match=r"unsupported model-set file type '\.txt'"):
        save_model_set(make_set(p=2), tmp_path / "m.txt")
    with pytest.raises(ModelFileError, match=r"directory .* does not exist"):
        save_model_set(make_set(p=2), tmp_path / "nope" / "m.npz")
