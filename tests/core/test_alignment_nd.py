"""Alignment over N-D grid graphs: identities recovered through crossings along every axis, the
spanning tree, and the face consistency check (a corrupted point's faces are reported)."""

from __future__ import annotations

import numpy as np
import pytest
from nd_sets import N_MODES, identities, modal_set, real_truth, truth

from lpv_model_server import align_modes
from lpv_model_server.alignment import edge_distances
from lpv_model_server.errors import InvalidValueError
from lpv_model_server.parameter_grid import ParameterGrid

AXES_2D = {"mach": np.linspace(0.5, 0.9, 7), "altitude": np.linspace(0.0, 9000.0, 5)}
AXES_3D = {"mach": np.linspace(0.5, 0.9, 4), "altitude": np.linspace(0.0, 9000.0, 3), "mass": [40e3, 50e3, 60e3]}


@pytest.mark.parametrize("axes", [AXES_2D, AXES_3D], ids=["2-D", "3-D"])
@pytest.mark.parametrize("metric", ["h2", "hinf"])
def test_identities_recovered_through_crossings_on_every_axis(axes: dict[str, np.ndarray], metric: str) -> None:
    ms = modal_set(axes)
    lam = truth(ms.grid)
    # the set really has crossings along the first and the last axis, and an unstable mode
    assert np.any(np.diff(np.sign(lam[:, 0].imag - lam[:, 1].imag)))
    assert np.any(np.diff(np.sign(lam[:, 2].imag - lam[:, 3].imag)))
    assert np.max(lam.real) > 0
    al = align_modes(ms, metric=metric)
    assert al.sigma > np.max(lam.real) and al.grid == ms.grid
    ids = identities(al.eigenvalues, ms.grid)
    # every aligned mode carries one and the same true mode at every point
    assert np.all(ids == ids[0]) and sorted(ids[0]) == list(range(N_MODES))
    np.testing.assert_allclose(al.eigenvalues, lam[:, ids[0]], rtol=1e-9)
    assert al.inconsistent_faces == ()
    # the tree: every point but 0 has a neighbour as parent, and following parents reaches 0
    g = ms.grid
    assert al.parents[0] == -1
    for i in range(1, g.size):
        d = np.abs(np.subtract(g.multi_index(i), g.multi_index(int(al.parents[i]))))
        assert d.sum() == 1
        seen, j = set(), i
        while j != 0:
            assert j not in seen
            seen.add(j)
            j = int(al.parents[j])


def test_aligned_blocks_vary_smoothly_across_every_edge() -> None:
    # Basis matching along the tree: neighbouring aligned B and C differ by O(grid step), not by a rotation.
    ms = modal_set(AXES_2D)
    al = align_modes(ms)
    steps = [np.abs(al.models[int(i)].model.b - al.models[int(j)].model.b).max() for i, j, _ in ms.grid.edges()]
    scale = np.abs(al.models[0].model.b).max()
    assert max(steps) < 0.5 * scale


def test_a_corrupted_point_makes_its_faces_inconsistent() -> None:
    # Point 23 = (mach index 4, altitude index 3): the output shapes of two mode pairs exchanged (seed 1).
    corrupt = 23
    for metric in ("h2", "hinf"):
        al = align_modes(modal_set(AXES_2D, seed=1, corrupt=corrupt), metric=metric)
        assert al.inconsistent_faces, metric
        for face in al.inconsistent_faces:
            assert corrupt in face["points"] and face["axes"] == ["mach", "altitude"] and face["modes"]
    assert align_modes(modal_set(AXES_2D, seed=1)).inconsistent_faces == ()


def test_inconsistent_edge_is_reported_on_both_of_its_faces() -> None:
    # Closed form of the check: make one interior edge's distances prefer a swap of modes 0 and 1 by a thin
    # margin (the tree avoids the least certain edges), and the two faces sharing that edge must report
    # exactly those two modes; no other face may.
    ms = modal_set(AXES_2D)
    al = align_modes(ms)
    g = ms.grid
    edges = g.edges()
    dist = np.stack([edge_distances(al.models[int(i)], al.models[int(j)], sigma=al.sigma) for i, j, _ in edges])
    target = next(e for e, (i, j, a) in enumerate(edges)
                  if a == 0 and g.multi_index(int(i)) == (2, 2))  # edge (2, 2) - (3, 2) along mach
    d = np.full((N_MODES, N_MODES), 10.0)
    np.fill_diagonal(d, 1.0)
    d[0, 0] = d[1, 1] = 1.01
    d[0, 1] = d[1, 0] = 1.0  # swap wins by 1 %, the weakest margin of the grid
    dist[target] = d
    # the aligned models are in aligned order already: the identity is every other edge's matching
    res = align_modes(list(al.models), grid=g, sigma=al.sigma, distances=dist)
    i, j = (int(v) for v in edges[target, :2])
    faces = res.inconsistent_faces
    assert len(faces) == 2
    for face in faces:
        assert i in face["points"] and j in face["points"] and face["modes"] == [0, 1]


def test_precomputed_distances_give_the_same_alignment() -> None:
    ms = modal_set(AXES_2D)
    al = align_modes(ms)
    from lpv_model_server import modal_form_set

    modal = modal_form_set(ms)
    dist = [edge_distances(modal[int(i)], modal[int(j)], sigma=al.sigma) for i, j, _ in ms.grid.edges()]
    again = align_modes(modal, grid=ms.grid, sigma=al.sigma, distances=dist)
    np.testing.assert_array_equal(again.permutations, al.permutations)
    with pytest.raises(ValueError, match="distances have shape"):
        align_modes(modal, grid=ms.grid, sigma=al.sigma, distances=dist[:-1])


def _real_identities(al_eigenvalues: np.ndarray, ms_grid: ParameterGrid, count: int) -> np.ndarray:
    """For every point and aligned real mode, the true real mode whose eigenvalue it carries."""
    real = np.flatnonzero(np.abs(al_eigenvalues[0].imag) == 0)
    assert real.size == count
    d = np.abs(al_eigenvalues[:, real, None].real - real_truth(ms_grid, count)[:, None, :])
    return np.argmin(d, axis=2)


def test_weakly_observable_real_modes_are_matched_by_order_on_grids_with_faces() -> None:
    # Four lag-like real modes whose residues (1e-3, a new direction at every point) eq. (12) cannot
    # tell apart: matched by distance they are scrambled and faces come out inconsistent; matched by
    # the order of their eigenvalues (which never meet) every identity holds and no face is flagged.
    ms = modal_set(AXES_2D, real=4)
    by_distance = align_modes(ms, real_modes="distance")
    assert by_distance.real_modes == "distance" and by_distance.inconsistent_faces
    assert {k for f in by_distance.inconsistent_faces for k in f["modes"]} <= \
        set(np.flatnonzero(np.asarray(by_distance.models[0].block_sizes) == 1))
    for rule in ("auto", "order"):
        al = align_modes(ms, real_modes=rule)  # type: ignore[arg-type]
        assert al.real_modes == "order" and al.inconsistent_faces == ()
        ids = _real_identities(al.eigenvalues, ms.grid, 4)
        assert np.all(ids == ids[0]) and sorted(ids[0]) == [0, 1, 2, 3]
        # the oscillatory modes are still matched by distance, through their crossings
        cx = identities(al.eigenvalues[:, np.abs(al.eigenvalues[0].imag) > 0], ms.grid)
        assert np.all(cx == cx[0]) and sorted(cx[0]) == list(range(N_MODES))


def test_a_path_keeps_the_papers_distance_matching_of_real_modes() -> None:
    # On a 1-D grid (no faces) "auto" is eq. (12) for every mode, Algorithm 1 unchanged.
    ms = modal_set({"mach": np.linspace(0.5, 0.9, 9)}, real=3)
    auto, dist = align_modes(ms), align_modes(ms, real_modes="distance")
    assert auto.real_modes == "distance"
    np.testing.assert_array_equal(auto.permutations, dist.permutations)
    order = align_modes(ms, real_modes="order")
    assert order.real_modes == "order"
    ids = _real_identities(order.eigenvalues, ms.grid, 3)
    assert np.all(ids == ids[0])


def test_unknown_real_modes_rule_is_refused() -> None:
    with pytest.raises(InvalidValueError, match="real_modes='rank'"):
        align_modes(modal_set(AXES_2D), real_modes="rank")  # type: ignore[arg-type]
