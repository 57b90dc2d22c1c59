"""Mode names in the report's figures and tables, read from the matplotlib artists (not the pixels):
the default set's physical names, and ``"mode k (w rad/s)"`` for a set without names."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from synthetic import make_smooth_set

from lpv_model_server.physics import assemble, generate_model_set, load_wing, point_mode_names
from lpv_model_server.pipeline import BuildResult, build_grid
from lpv_model_server.report import figures as F
from lpv_model_server.report.tables import write_cost_table


@pytest.fixture(scope="module")
def named() -> BuildResult:
    asm = assemble(load_wing("gtm-like"))
    ms = generate_model_set(asm)
    return build_grid(ms, delta=0.5, criterion="interpolation", energy=0.9, mode_names=point_mode_names(asm, ms.models))


def _legend_texts(ax) -> list[str]:
    leg = ax.get_legend()
    assert leg is not None, "the axes have no legend"
    return [t.get_text() for t in leg.get_texts()]


def test_alignment_figure_legend_names_every_aligned_mode(named: BuildResult) -> None:
    fig = F.fig_alignment(named)
    right = fig.axes[1]
    assert _legend_texts(right) == list(named.mode_names)
    assert "torsion 1" in named.mode_names and "bending 1" in named.mode_names
    # each legend entry is the line of its aligned mode: the frequencies |lambda| of that mode
    lines = [ln for ln in right.get_lines() if not ln.get_label().startswith("_")]
    for j in (0, 8, len(lines) - 1):
        assert lines[j].get_label() == named.mode_names[j]
        assert list(lines[j].get_ydata()) == pytest.approx(abs(named.alignment.eigenvalues[:, j]))


def test_frequency_response_and_cost_figures_name_the_modes(named: BuildResult, tmp_path: Path) -> None:
    j = named.mode_names.index("torsion 1")
    fig = F.fig_mode_frequency_response(named, j)
    assert fig.axes[1].get_title() == f"after alignment: aligned mode #{j} (torsion 1)"
    cm = named.cmca
    fig = F.fig_modal_costs(named, cm.costs_sigma, cm.composite_sigma, "costs")
    ticks = [t.get_text() for t in fig.axes[1].get_xticklabels()]  # left, right, colour bar
    assert ticks == [f"{k}: {named.mode_names[k]}" for k in F.ranking(cm.composite_sigma)]
    table = write_cost_table(named, cm.composite_sigma, tmp_path / "t.csv")
    with table.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["name"] for r in rows] == [named.mode_names[int(r["mode"])] for r in rows]
    assert {r["name"] for r in rows if r["unstable"] == "1"} == {named.mode_names[k] for k in cm.forced}


def test_a_set_without_names_is_labelled_by_index_and_frequency() -> None:
    ms, true_eig = make_smooth_set(p=8, m=4, rigid=False)
    res = build_grid(ms, delta=0.5, n_modes=2)
    texts = _legend_texts(F.fig_alignment(res).axes[1])
    w = sorted(abs(true_eig[0]))
    assert len(texts) == 4
    for k, (t, wk) in enumerate(zip(texts, w, strict=True)):
        assert t.startswith(f"mode {k + 1} (") and float(t.split("(")[1].split()[0]) == pytest.approx(wk, rel=5e-3)
