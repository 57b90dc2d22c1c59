"""Mode names through alignment, the JSON summary and the grid: given names follow the aligned modes,
changes of character are warned about, and a set without names gets ``"mode k (w rad/s)"``."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import make_smooth_set

from lpv_model_server.errors import InvalidValueError
from lpv_model_server.mode_names import character, fallback_name
from lpv_model_server.pipeline import build_grid, summary


def test_fallback_name_is_one_based_with_three_significant_digits() -> None:
    assert fallback_name(0, 12.3456) == "mode 1 (12.3 rad/s)"
    assert fallback_name(4, 0.5) == "mode 5 (0.500 rad/s)"
    assert fallback_name(9, 3.14159) == "mode 10 (3.14 rad/s)"
    assert fallback_name(2, 1234.5) == "mode 3 (1234 rad/s)"


def test_character_is_the_name_before_its_first_digit() -> None:
    assert character("torsion 12") == "torsion"
    assert character("lag 3 of torsion 1") == "lag"
    assert character("lag 1 strip 12 of bending 1") == "lag"
    assert character("aileron") == "aileron"


def test_a_set_without_names_gets_index_and_first_point_frequency() -> None:
    ms, true_eig = make_smooth_set(p=10, m=5, rigid=False)
    res = build_grid(ms, delta=0.5, n_modes=3)
    s = summary(res)
    # the set's construction: point 0 keeps the natural-frequency order of its true eigenvalues
    aero = sorted(float(abs(z)) for z in true_eig[0])
    assert all(8.0 <= w < 100.0 for w in aero)
    assert s["mode_names"] == [f"mode {k + 1} ({w:.{1 if w >= 10 else 2}f} rad/s)" for k, w in enumerate(aero)]
    assert s["retained_mode_names"] == [s["mode_names"][j] for j in res.cmca.retained]
    assert s["mode_name_warnings"] == [] and s["mode_names_source"].startswith("fallback")
    # the grid keeps no names (its file is the one of before names existed) but labels its modes alike
    assert res.grid.mode_names == ()
    assert res.grid.mode_labels == tuple(s["retained_mode_names"])


@pytest.fixture(scope="module")
def crossing():
    """The synthetic set with a frequency crossing, its reference alignment and per-point names: aligned
    mode j is called NAMES[j] at every point, written in each point's own (frequency) order."""
    ms, _ = make_smooth_set(p=12, m=5)
    ref = build_grid(ms, delta=0.5, n_modes=3)
    perm = ref.alignment.permutations
    assert np.any(perm != perm[0]), "the set's modes should change frequency order"
    rows = []
    for i in range(perm.shape[0]):
        row = [""] * perm.shape[1]
        for j in range(perm.shape[1]):
            row[perm[i, j]] = NAMES[j]
        rows.append(row)
    return ms, ref, rows


NAMES = ("bending 1", "torsion 1", "bending 2", "torsion 2", "lag 1 of torsion 1")


def test_given_names_follow_the_aligned_modes_through_a_crossing(crossing) -> None:
    ms, _ref, rows = crossing
    res = build_grid(ms, delta=0.5, n_modes=3, mode_names=rows)
    s = summary(res)
    assert s["mode_names"] == list(NAMES) and s["mode_name_warnings"] == []
    assert s["mode_names_source"] == "the set, checked at every grid point"
    assert res.grid.mode_names == tuple(NAMES[j] for j in res.cmca.retained)
    assert res.grid.mode_labels == ("rigid", *res.grid.mode_names)
    # the first point's names alone name the modes, unchecked
    first = summary(build_grid(ms, delta=0.5, n_modes=3, mode_names=rows[:1]))
    assert first["mode_names"] == list(NAMES) and first["mode_names_source"] == "the set, first grid point only"


def test_a_change_of_character_is_warned_about_at_its_points(crossing) -> None:
    ms, ref, rows = crossing
    perm = ref.alignment.permutations
    bad = [list(r) for r in rows]
    for i in (7, 9):  # aligned modes 1 and 2 swap their names there: torsion <-> bending
        a, b = perm[i, 1], perm[i, 2]
        bad[i][a], bad[i][b] = bad[i][b], bad[i][a]
    s = summary(build_grid(ms, delta=0.5, n_modes=3, mode_names=bad))
    assert s["mode_names"] == list(NAMES)
    warn = {w["mode"]: w for w in s["mode_name_warnings"]}
    assert sorted(warn) == [1, 2]
    assert warn[1]["points"] == [7, 9] and warn[1]["names"] == ["bending 2", "bending 2"]
    assert warn[2]["points"] == [7, 9] and warn[2]["names"] == ["torsion 1", "torsion 1"]
    assert "aligned mode 1 (torsion 1) is mostly bending at 2 of 12 grid points, first at grid point 7" \
        in warn[1]["message"]
    # a renumbering within one character is no change
    renum = [list(r) for r in rows]
    renum[5][perm[5, 0]] = "bending 7"
    assert summary(build_grid(ms, delta=0.5, n_modes=3, mode_names=renum))["mode_name_warnings"] == []


@pytest.mark.parametrize(("change", "text"), [
    (lambda rows: rows[:3], "mode names are given for 3 grid points but the grid has 12"),
    (lambda rows: [r[:-1] for r in rows], "4 mode names for 5 aeroelastic modes"),
    (lambda rows: [*rows[:4], [rows[4][0]] * 5, *rows[5:]], r"grid point 4 \(mach 0.638.*repeated"),
])
def test_bad_names_name_the_point(crossing, change, text: str) -> None:
    ms, _ref, rows = crossing
    with pytest.raises(InvalidValueError, match=text):
        build_grid(ms, delta=0.5, n_modes=3, mode_names=change(rows))
