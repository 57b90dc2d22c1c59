"""``lpv-grid`` on Mach x altitude envelopes: generate (preset and YAML altitude lists), build, inspect,
sweep and report on real files; the inconsistent-face stop; bad envelopes give one ERROR line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from nd_sets import modal_set

from lpv_model_server.cli.grid import main
from lpv_model_server.io import grid_id, load_grid, load_model_set, save_model_set
from lpv_model_server.physics import generate_model_set, load_wing
from lpv_model_server.pipeline import build_grid

AXES = {"mach": np.linspace(0.5, 0.9, 7), "altitude": np.linspace(0.0, 9000.0, 5)}


@pytest.fixture(scope="module")
def envelope(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("env") / "envelope.npz"
    assert main(["generate", "--preset", "gtm-like-envelope", "-o", str(path), "--quiet"]) == 0
    return path


def test_envelope_preset_is_table_1_mach_by_altitudes_around_cruise(envelope: Path) -> None:
    ms = load_model_set(envelope)
    cruise = load_wing("gtm-like")
    assert ms.parameter_names == ("mach", "altitude")
    np.testing.assert_array_equal(ms.grid.values[0], cruise.mach)
    alts = ms.grid.values[1]
    assert alts.size >= 4 and alts[0] < cruise.altitude < alts[-1]
    # the cruise-altitude slice is the default 1-D set, bit for bit
    k = int(np.flatnonzero(alts == cruise.altitude)[0])
    one = generate_model_set(cruise)
    np.testing.assert_array_equal(ms.stacked("a")[:, k], one.a)
    # and the flutter boundary moves with altitude: lower (denser) flutters at a lower Mach
    zeta = np.array([np.min(-np.linalg.eigvals(m.a).real / np.abs(np.linalg.eigvals(m.a)))
                     for m in ms.models]).reshape(ms.shape)
    onset = [float(ms.grid.values[0][np.argmax(zeta[:, a] < 0)]) for a in range(alts.size)]
    assert all(zeta[-1, a] < 0 for a in range(alts.size))
    assert onset == sorted(onset) and onset[0] < onset[-1]


def test_build_inspect_sweep_report(envelope: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, js = tmp_path / "grid.npz", tmp_path / "summary.json"
    # With the unsteady (minimum-state) aerodynamics of the default wing, the eq. (12) distances of its
    # real lag modes do not tell them apart: matched by distance, the face check finds inconsistent faces,
    # all of them among real (1 x 1) modes, and the build stops unless told to go on ...
    ms = load_model_set(envelope)
    cmd = ["build", str(envelope), "--delta", "5", "--energy", "0.9", "-o", str(out), "--quiet"]
    assert main([*cmd, "--real-modes", "distance"]) == 1
    assert not out.exists()
    by_distance = build_grid(ms, delta=5.0, energy=0.9, allow_inconsistent=True, real_modes="distance")
    sizes = by_distance.alignment.models[0].block_sizes
    assert by_distance.alignment.inconsistent_faces
    assert all(sizes[k] == 1 for f in by_distance.alignment.inconsistent_faces for k in f["modes"])
    # ... while by default (real modes by the order of their eigenvalues on a grid with faces) every face
    # is consistent and the build needs no --allow-inconsistent.
    assert main([*cmd, "--json", str(js)]) == 0
    s = json.loads(js.read_text())
    ref = build_grid(ms, delta=5.0, energy=0.9)
    assert s["inconsistent_faces"] == [] and s["real_modes"] == "order"
    # Where the divergence root veers through the lag roots (Mach 0.80-0.85), the shape of a real branch
    # turns round inside two cells: reported as twisted faces (a warning), the same as the library's.
    assert s["twisted_faces"] == [dict(f) for f in ref.alignment.twisted_faces]
    assert s["twisted_faces"] and all(sizes[k] == 1 for f in s["twisted_faces"] for k in f["modes"])
    assert load_grid(out).provenance["real_modes"] == "order"
    assert s["axes"] == ms.grid.as_dict()
    assert s["retained"] == {n: list(r) for n, r in zip(ms.grid.names, ref.reduction.retained_axes, strict=True)}
    assert np.array(s["aligned_eigenvalues"]).shape == (*ms.shape, ref.alignment.n_modes, 2)
    assert len(s["inconsistent_faces"]) == len(ref.alignment.inconsistent_faces)
    err = s["max_interpolation_error"]
    assert err["value"] == pytest.approx(max(ref.reduction.dropped_errors.values())) and err["value"] <= 5.0
    assert ref.reduction.dropped_errors[err["point"]["index"]] == pytest.approx(err["value"])
    assert "parameter" not in s and s["retained_points"] == list(ref.reduction.retained)
    grid = load_grid(out)
    assert s["grid_id"] == grid_id(grid) and grid.parameter_names == ("mach", "altitude")
    assert grid.models.shape == tuple(len(r) for r in ref.reduction.retained_axes)
    capsys.readouterr()
    assert main(["inspect", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["axes"] == grid.grid.as_dict() and info["grid_id"] == s["grid_id"]
    sw = tmp_path / "sweep.json"
    assert main(["sweep", str(envelope), "--criterion", "interpolation", "--deltas", "0.2", "2", "--json", str(sw),
                 "--quiet"]) == 0
    rows = json.loads(sw.read_text())["rows"]
    assert rows[0]["retained"] >= rows[1]["retained"] and len(rows[0]["retained_axes"]) == 2
    rep = tmp_path / "report"
    assert main(["report", str(envelope), str(out), "-o", str(rep), "--quiet"]) == 0
    names = sorted(p.name for p in rep.iterdir())
    for fig in ("env01_flutter_boundary.png", "env02_retained_subgrid.png", "env03_interpolation_error.png"):
        assert fig in names and (rep / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "env01_flutter_boundary.png" in (rep / "index.html").read_text()


def test_inconsistent_faces_stop_the_build_unless_allowed(tmp_path: Path) -> None:
    # The corrupted point of tests/core/test_alignment_nd.py, through the command line.
    path = tmp_path / "corrupt.npz"
    save_model_set(modal_set(AXES, seed=1, corrupt=23), path)
    out, js = tmp_path / "g.npz", tmp_path / "s.json"
    cmd = [sys.executable, "-m", "lpv_model_server.cli.grid", "build", str(path), "--delta", "0.1", "--modes", "6",
           "-o", str(out), "--json", str(js), "--quiet"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 1 and not out.exists()
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ERROR: ") and "inconsistent" in lines[0]
    assert "points [" in lines[0] and "23" in lines[0] and "--allow-inconsistent" in lines[0]
    res = subprocess.run([*cmd, "--allow-inconsistent"], capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    faces = json.loads(js.read_text())["inconsistent_faces"]
    assert faces and all(23 in f["points"] for f in faces)
    assert load_grid(out).provenance["inconsistent_faces"] == len(faces)


@pytest.mark.parametrize(("altitude", "text"), [
    ("[11000.0, 10000.0]", "key 'flight.altitude': a list of altitudes must be strictly increasing"),
    ("[11000.0, 90000.0]", "key 'flight.altitude': must be within the standard atmosphere"),
    ("[]", "key 'flight.altitude': expected a non-empty list"),
])
def test_bad_altitude_lists(tmp_path: Path, altitude: str, text: str) -> None:
    wing = tmp_path / "wing.yaml"
    wing.write_text(f"extends: gtm-like\nflight:\n  altitude: {altitude}\n", encoding="utf-8")
    res = subprocess.run([sys.executable, "-m", "lpv_model_server.cli.grid", "generate", "--preset", str(wing), "-o",
                          str(tmp_path / "x.npz")], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 1 and not (tmp_path / "x.npz").exists()
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("ERROR: ") and text in res.stderr, res.stderr


def test_yaml_altitude_list_makes_a_two_axis_set(tmp_path: Path) -> None:
    wing = tmp_path / "wing.yaml"
    wing.write_text("extends: goland\nflight:\n  altitude: [0.0, 3000.0]\n", encoding="utf-8")
    out = tmp_path / "goland.mat"
    assert main(["generate", "--preset", str(wing), "-o", str(out), "--quiet"]) == 0
    ms = load_model_set(out)
    assert ms.parameter_names == ("mach", "altitude") and ms.shape[1] == 2


def test_both_flutter_boundaries_are_drawn_and_agree_at_every_altitude(envelope: Path) -> None:
    """The envelope report draws the state-space models' flutter boundary (the zero-damping contour on the
    grid and the onset from the eigenvalues, refined between grid points) and the p-k solver's flutter
    Mach per altitude, both stored by generate; at every altitude they agree within 0.01 Mach (issue 12,
    item 3).  Read from the figure's artists."""
    from matplotlib.contour import ContourSet

    from lpv_model_server.io import load_flutter_points, load_point_mode_names
    from lpv_model_server.physics import flutter_analysis, state_space_flutter
    from lpv_model_server.report.envelope import fig_flutter_boundary

    ms = load_model_set(envelope)
    alts = ms.grid.values[1].tolist()
    points = load_flutter_points(envelope)
    assert list(points) == alts
    # the stored points are the solvers' on the 1-D wing at that altitude (the scan from the set's lowest Mach)
    cfg = load_wing("gtm-like-envelope")
    top = cfg.with_changes(altitude=alts[-1], altitudes=())
    assert points[alts[-1]] == (flutter_analysis(top).flutter_mach, state_space_flutter(top, start=0.5).mach)
    res = build_grid(ms, delta=5.0, energy=0.9, mode_names=load_point_mode_names(envelope))
    ax = fig_flutter_boundary(res, points).axes[0]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len(texts) == 3 and texts[0].startswith("state-space models on the grid, ζ = 0: ")
    assert "torsion 1" in texts[0] and texts[1].startswith("state-space models: onset") and texts[2].startswith("p-k")
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    ss_line, pk_line = lines[texts[1]], lines[texts[2]]
    assert list(ss_line.get_ydata()) == alts == list(pk_line.get_ydata())
    for h, ss, pk in zip(alts, ss_line.get_xdata(), pk_line.get_xdata(), strict=True):
        assert (pk, ss) == points[h] and abs(ss - pk) < 0.01, (h, ss, pk)
    # The contour crosses each altitude line at a vertex of that altitude (marching squares on the grid),
    # inside the grid interval where the eigenvalue onset is: it is the onset up to the grid's resolution.
    (contour,) = [c for c in ax.collections if isinstance(c, ContourSet)]
    xy = np.concatenate([p.vertices for p in contour.get_paths()])
    mach = ms.grid.values[0]
    for h, ss in zip(alts, ss_line.get_xdata(), strict=True):
        k = int(np.searchsorted(mach, ss))
        on = xy[np.abs(xy[:, 1] - h) < 1e-6 * h, 0]
        assert on.size and mach[k - 1] < on.min() < mach[k], (h, on, ss)
