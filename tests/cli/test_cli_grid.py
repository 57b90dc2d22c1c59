"""``lpv-grid`` end to end on real files: exit codes, JSON summary consistent with the library."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from independent import checked_build

from lpv_model_server.cli.grid import main
from lpv_model_server.io import grid_id, load_grid, save_model_set


@pytest.fixture
def models_file(tmp_path: Path, smooth_set) -> Path:
    ms, _ = smooth_set(p=10, m=5, unstable_mode=True)
    path = tmp_path / "models.npz"
    save_model_set(ms, path)
    return path


def test_build_writes_grid_and_consistent_summary(tmp_path: Path, models_file: Path, smooth_set, capsys) -> None:
    out, js = tmp_path / "grid.npz", tmp_path / "summary.json"
    code = main(["build", str(models_file), "--norm", "h2", "--delta", "0.5", "--criterion", "optimal",
                 "--modes", "3", "-o", str(out), "--json", str(js), "--quiet"])
    assert code == 0
    summary = json.loads(js.read_text())
    ms, _ = smooth_set(p=10, m=5, unstable_mode=True)
    ref = checked_build(ms, norm="h2", delta=0.5, criterion="optimal", n_modes=3)
    assert summary["retained_points"] == list(ref.reduction.retained)
    assert summary["retained_modes"] == list(ref.cmca.retained)
    assert summary["permutations"] == ref.alignment.permutations.tolist()
    np.testing.assert_allclose(summary["modal_costs"]["sigma_shifted"], ref.cmca.composite_sigma, rtol=1e-12)
    stable = summary["modal_costs"]["stable_only"]
    assert [v is None for v in stable] == list(np.isnan(ref.cmca.composite_stable))
    assert summary["sigma"] == pytest.approx(ref.alignment.sigma) and summary["sigma"] > 0
    assert len(summary["aligned_eigenvalues"]) == 10 and len(summary["aligned_eigenvalues"][0]) == 5
    assert all(pair[1] >= 0 for row in summary["aligned_eigenvalues"] for pair in row)
    assert set(summary["dropped_errors"]) == {str(j) for j in set(range(10)) - set(ref.reduction.retained)}
    assert summary["dropped_errors"] == {str(j): e for j, e in ref.reduction.dropped_errors.items()}
    grid = load_grid(out)
    assert summary["grid_id"] == grid_id(grid)
    assert grid.provenance["retained_points"] == summary["retained_points"]
    assert main(["inspect", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["grid_id"] == summary["grid_id"]


def test_sweep_counts_do_not_grow_with_delta(tmp_path: Path, models_file: Path) -> None:
    js = tmp_path / "sweep.json"
    assert main(["sweep", str(models_file), "--json", str(js), "--quiet", "--deltas", "0.01", "0.1", "1", "10"]) == 0
    rows = json.loads(js.read_text())["rows"]
    counts = [r["retained"] for r in rows]
    assert counts == sorted(counts, reverse=True) and counts[0] >= counts[-1] >= 2


def test_exit_codes_and_one_line_errors(tmp_path: Path, models_file: Path, capsys) -> None:
    assert main(["build", str(tmp_path / "missing.npz"), "--delta", "1", "--modes", "2", "-o",
                 str(tmp_path / "g.npz")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ERROR: ") and "missing.npz" in err[0]
    assert not (tmp_path / "g.npz").exists()
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file at all")
    assert main(["inspect", str(bad)]) == 1
    with pytest.raises(SystemExit) as exc:
        main(["build", str(models_file), "--delta", "-1", "--modes", "2", "-o", "x.npz"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["build", str(models_file), "--delta", "1", "-o", "x.npz"])  # neither --modes nor --energy
    assert exc.value.code == 2
    assert main([]) == 2


@pytest.mark.parametrize("verb", ["generate", "build", "sweep", "flutter", "inspect", "report"])
def test_every_verb_has_help(verb: str) -> None:
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, "-m", "lpv_model_server.cli.grid", verb, "--help"], capture_output=True,
                          text=True, env=env, timeout=120, check=False)
    assert proc.returncode == 0 and "usage: lpv-grid" in proc.stdout


def test_flutter_text_output_names_speed_frequency_and_mode(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["flutter", "--preset", "goland"]) == 0
    lines = dict(line.split(": ", 1) for line in capsys.readouterr().out.splitlines())
    # Goland wing, strip theory with Theodorsen's function: about 137 m/s and 70 rad/s at sea level
    # (M. Goland, J. Appl. Mech. 12 (1945) A197-A208).
    assert abs(float(lines["flutter_speed"]) - 137.0) < 1.5
    assert abs(float(lines["flutter_frequency"]) - 70.0) < 1.5
    assert lines["mode_label"] == "torsion 1"
    # and the onset from the eigenvalues of the generated state-space models (minimum-state lags)
    assert lines["aerodynamics"] == "minimum-state"
    assert abs(float(lines["state_space_flutter_speed"]) - 137.0) < 0.02 * 137.0
    assert abs(float(lines["mach_difference"])) < 0.01
    assert int(lines["state_space_flutter_n_states"]) == 2 + 2 * 10 + 8
    assert 0 < float(lines["state_space_flutter_lag_fit_error"]) < 0.05


def test_flutter_json_reports_both_methods(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["flutter", "--preset", "goland", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["state_space"]["mach"] - data["flutter_mach"] == pytest.approx(data["mach_difference"])
    assert data["state_space"]["density"] == pytest.approx(data["density"])


def test_stations_go_from_the_model_set_file_into_the_grid(tmp_path: Path, smooth_set) -> None:
    ms, _ = smooth_set(p=10, m=5, unstable_mode=True)
    with_st, without = tmp_path / "with.npz", tmp_path / "without.npz"
    stations = {"s1": 2.0, "tip": 10.5}
    save_model_set(ms, with_st, stations=stations)
    save_model_set(ms, without)
    for src, want in ((with_st, stations), (without, None)):
        out = tmp_path / f"grid_{src.stem}.npz"
        assert main(["build", str(src), "--delta", "0.5", "--modes", "3", "-o", str(out), "--quiet"]) == 0
        assert load_grid(out).provenance.get("station_positions") == want


def test_generate_records_the_preset_stations(tmp_path: Path) -> None:
    from lpv_model_server.io import load_stations
    from lpv_model_server.physics import load_wing

    out = tmp_path / "models.npz"
    assert main(["generate", "--preset", "gtm-like", "-o", str(out), "--quiet"]) == 0
    cfg = load_wing("gtm-like")
    got = load_stations(out)
    # The preset's sensor span fractions times its semi-span, root to tip; the names are the
    # <s> of the outputs bend_<s> ... (the station with span fraction 1 is "tip").
    assert list(got.values()) == [f * cfg.semi_span for f in cfg.sensors]
    assert list(got)[-1] == "tip" and len(got) == len(cfg.sensors)
    outputs = load_model_set_names(out)
    assert all(f"bend_{s}" in outputs and f"torsion_rate_{s}" in outputs for s in got)


def load_model_set_names(path: Path) -> tuple[str, ...]:
    from lpv_model_server.io import load_model_set

    return load_model_set(path)[0].output_names


def test_real_modes_rule_is_recorded_only_when_it_is_not_the_papers(tmp_path: Path) -> None:
    # 1-D: by default every mode is matched by eq. (12), and the grid file is byte for byte the one of
    # an explicit --real-modes distance (no new provenance key, so 1-D grid ids stay as they were);
    # --real-modes order is recorded, and `report` re-runs the build with it.
    from nd_sets import modal_set

    path = tmp_path / "m.npz"
    save_model_set(modal_set({"mach": np.linspace(0.5, 0.9, 9)}, real=3), path)
    files = {}
    for rule in ("auto", "distance", "order"):
        files[rule] = tmp_path / f"{rule}.npz"
        assert main(["build", str(path), "--delta", "0.5", "--modes", "4", "--real-modes", rule,
                     "-o", str(files[rule]), "--quiet"]) == 0
    assert files["auto"].read_bytes() == files["distance"].read_bytes()
    assert "real_modes" not in load_grid(files["auto"]).provenance
    assert load_grid(files["order"]).provenance["real_modes"] == "order"
    assert main(["report", str(path), str(files["order"]), "-o", str(tmp_path / "rep"), "--quiet"]) == 0


def test_help_imports_no_heavy_library() -> None:
    # `lpv-grid --help` answers at once: of the numerical libraries only NumPy is imported.  Measured with
    # `python -X importtime`: scipy.linalg alone costs about 0.25 s, scipy.io 0.12 s, h5py 0.03 s.
    heavy = ("scipy", "h5py", "control", "matplotlib", "dask", "distributed", "numba", "rclpy", "yaml")
    code = ("import contextlib, io, sys\nfrom lpv_model_server.cli.grid import main\n"
            "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n    main(['--help'])\n"
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({heavy!r})))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert proc.stdout.strip() == "[]", proc.stdout
