"""Mode names of the default (gtm-like) set end to end on real files: the model-set file, the JSON
summary of ``lpv-grid build``, the grid file and ``lpv-grid inspect``; a set without names gets
``"mode k (w rad/s)"`` and a grid file without the optional entry, as before names existed."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lpv_model_server.cli.grid import main
from lpv_model_server.io import (
    grid_id,
    load_grid,
    load_mode_names,
    load_model_set,
    load_point_mode_names,
    save_model_set,
)
from lpv_model_server.io.npz_container import read_npz
from lpv_model_server.physics import assemble, load_wing, mode_names

BUILD = ["--delta", "0.5", "--criterion", "interpolation", "--energy", "0.9", "--quiet"]
#: The metadata fields of a grid file before names existed (schema version 1).
OLD_FIELDS = {"parameter_name", "rigid_states", "state_names", "input_names", "disturbance_names", "output_names",
              "modes", "provenance"}


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("names")
    models, grid, js = out / "models.npz", out / "grid.npz", out / "s.json"
    assert main(["generate", "--preset", "gtm-like", "-o", str(models), "--quiet"]) == 0
    assert main(["build", str(models), *BUILD, "-o", str(grid), "--json", str(js)]) == 0
    return {"models": models, "grid": grid, "summary": json.loads(js.read_text()), "dir": out}


def _metadata(path: Path) -> dict[str, Any]:
    return dict(json.loads(str(read_npz(str(path), kind="grid")["metadata"][()])))


def test_the_file_names_every_mode_of_every_point(built: dict[str, Any]) -> None:
    ms = load_model_set(built["models"])
    rows = load_point_mode_names(built["models"])
    asm = assemble(load_wing("gtm-like"))
    assert len(rows) == len(ms) and rows[0] == load_mode_names(built["models"])
    for i in (0, 9, len(ms) - 1):
        assert rows[i] == mode_names(asm, ms[i])  # each point named on its own
    for row in rows:
        # 20 structural modes and one lag mode per minimum-state lag state (issue 12, item 2)
        assert sum(not n.startswith("lag") for n in row) == 20
        assert sum(n.startswith("lag") for n in row) == sum(s.startswith("lag") for s in ms[0].state_names) == 8
    # at Mach 0.5 the structural modes are the in-vacuo modes in frequency order (the beam's own labels
    # from its bending / torsion degrees of freedom)
    assert [n for n in rows[0] if not n.startswith("lag")] == list(asm.beam.labels)


def test_the_json_names_the_aligned_modes_and_the_flutter_mode(built: dict[str, Any]) -> None:
    s, rows = built["summary"], load_point_mode_names(built["models"])
    assert s["mode_names"] == list(rows[0])  # point 0 keeps its order
    assert s["retained_mode_names"] == [s["mode_names"][j] for j in s["retained_modes"]]
    assert s["mode_names_source"] == "the set, checked at every grid point"
    # The flutter mode of the default set is torsion 1 (README, issue 12): the first aligned eigenvalue with
    # a positive real part, at Mach 0.78.
    eig = np.array(s["aligned_eigenvalues"])
    i, j = next((i, j) for i in range(eig.shape[0]) for j in range(eig.shape[1]) if eig[i, j, 0] > 0)
    assert s["parameter"][i] == 0.78 and s["mode_names"][j] == "torsion 1" and j in s["unstable_modes"]
    # Each warning says truly where the aligned mode's character differs from its first-point name's.
    perm = s["permutations"]
    assert s["mode_name_warnings"]
    for w in s["mode_name_warnings"]:
        j, kind = w["mode"], w["name"].split()[0]
        there = [rows[i][perm[i][j]] for i in range(len(rows))]
        assert w["points"] == [i for i, n in enumerate(there) if n.split()[0] != kind]
        assert w["names"] == [there[i] for i in w["points"]] and w["name"] == s["mode_names"][j]


def test_the_grid_file_carries_the_retained_names(built: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    s = built["summary"]
    meta = _metadata(built["grid"])
    assert meta["mode_names"] == s["retained_mode_names"] and set(meta) == OLD_FIELDS | {"mode_names"}
    grid = load_grid(built["grid"])
    assert grid.mode_names == tuple(s["retained_mode_names"]) and "torsion 1" in grid.mode_names
    assert grid.mode_labels == ("rigid", *s["retained_mode_names"])
    assert grid_id(grid) == s["grid_id"]
    capsys.readouterr()
    assert main(["inspect", str(built["grid"]), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert [m["label"] for m in info["modes"]] == list(grid.mode_labels)


def test_a_set_without_names_gets_fallback_names_and_an_unchanged_grid_file(built: dict[str, Any]) -> None:
    out: Path = built["dir"]
    plain, grid_file, js = out / "plain.npz", out / "plain_grid.npz", out / "plain.json"
    save_model_set(load_model_set(built["models"]), plain)  # the same models, no names
    assert load_point_mode_names(plain) == ()
    assert main(["build", str(plain), *BUILD, "-o", str(grid_file), "--json", str(js)]) == 0
    s = json.loads(js.read_text())
    named = built["summary"]
    # the same build, the same retained modes; names "mode k (w rad/s)", k 1-based, w = |lambda| at Mach 0.5
    assert s["retained_modes"] == named["retained_modes"] and s["mode_name_warnings"] == []
    w = np.hypot(*np.array(s["aligned_eigenvalues"][0]).T)
    assert len(s["mode_names"]) == w.size == 28
    for k, (name, wk) in enumerate(zip(s["mode_names"], w, strict=True)):
        assert name.startswith(f"mode {k + 1} (") and name.endswith(" rad/s)")
        assert float(name.split("(")[1].split()[0]) == pytest.approx(wk, rel=6e-3)
    # the grid file is as before names existed: no metadata entry, the old fields only; the arrays are those
    # of the named build's grid, whose file differs by its names only
    assert set(_metadata(grid_file)) == OLD_FIELDS
    a, b = read_npz(str(grid_file), kind="grid"), read_npz(str(built["grid"]), kind="grid")
    assert all(a[k].tobytes() == b[k].tobytes() for k in ("parameter", "A", "B", "C", "D", "E"))
    grid = load_grid(grid_file)
    assert grid.mode_names == () and grid.mode_labels == ("rigid", *s["retained_mode_names"])
    assert s["grid_id"] == grid_id(grid) != named["grid_id"]
