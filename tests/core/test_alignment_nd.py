"""Alignment over N-D grid graphs: identities recovered through crossings along every axis, the
spanning tree, and the face consistency check (a corrupted point's faces are reported)."""

from __future__ import annotations

import numpy as np
import pytest
from nd_sets import N_MODES, identities, modal_set, real_truth, truth

from lpv_model_server import ModelSet, StateSpaceModel, align_modes, modal_form_set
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


def test_every_tree_edge_leaves_no_rotation_to_gain() -> None:
    # After the basis matching, rotating a child's complex block by any theta (beta -> e^{j theta} beta,
    # gamma -> e^{-j theta} gamma) can only move its [B E] and C away from its parent's: brute force
    # over theta, sharing nothing with the closed form.  (A matching that rotated by z/|z| instead of
    # conj(z)/|z| doubles the angle it should remove.)
    from lpv_model_server.norms import modal_block_vectors

    ms = modal_set(AXES_2D)
    al = align_modes(ms)
    thetas = np.linspace(-np.pi, np.pi, 2001)
    for child in range(1, ms.grid.size):
        bc, gc = modal_block_vectors(al.models[child])
        bp, gp = modal_block_vectors(al.models[int(al.parents[child])])
        for j in range(al.n_modes):
            rot = np.exp(1j * thetas)[:, None]
            cost = 4 * np.sum(np.abs(rot * bc[j] - bp[j]) ** 2, axis=1) + \
                np.sum(np.abs(np.conj(rot) * gc[j] - gp[j]) ** 2, axis=1)
            assert abs(thetas[int(np.argmin(cost))]) <= 2 * np.pi / 2000, (child, j)


def _twisting_set(centre: tuple[float, float]) -> ModelSet:
    """A 5 x 5 set of one complex pair and one real mode whose input and output shapes turn by half a
    revolution on a loop round ``centre`` (angle phi / 2, phi the polar angle about the centre): a sign
    flip round the cell that contains it, none round any other.  Random dense basis at every point."""
    rng = np.random.default_rng(3)
    grid = ParameterGrid({"x": np.arange(5.0), "y": np.arange(5.0)})
    models = []
    for px, py in grid.points:
        half = 0.5 * np.arctan2(py - centre[1], px - centre[0])
        shape = np.array([np.cos(half), np.sin(half)])
        a = np.array([[-0.5, 8.0, 0.0], [-8.0, -0.5, 0.0], [0.0, 0.0, -3.0 - 0.1 * px]])
        b = np.array([[1.0, 0.3], [0.2, -0.7], shape])
        c = np.array([[0.8, 0.1, shape[0]], [-0.4, 0.9, shape[1]]])
        t = np.eye(3) + 0.3 * rng.normal(size=(3, 3))
        ti = np.linalg.inv(t)
        models.append(StateSpaceModel(t @ a @ ti, t @ b, c @ ti))
    return ModelSet.on_grid(grid, models)


def test_a_mode_whose_shape_turns_round_inside_a_cell_twists_that_face_only() -> None:
    # Closed form: the shape (cos phi/2, sin phi/2) changes sign once round the centre (1.5, 2.5), inside
    # the cell with lower corner (1, 2); every other loop encloses no centre.  The permutations agree
    # everywhere (two modes of different kinds), so no face is inconsistent.
    al = align_modes(_twisting_set((1.5, 2.5)))
    real = int(np.flatnonzero(np.asarray(al.models[0].block_sizes) == 1)[0])
    assert al.inconsistent_faces == ()
    assert [(f["cell"], f["modes"]) for f in al.twisted_faces] == [([1, 2], [real])]
    # without a turning shape (the centre far outside the grid) no face is twisted
    assert align_modes(_twisting_set((40.0, 40.0))).twisted_faces == ()


def _tree_edges(parents: np.ndarray) -> set[tuple[int, int]]:
    """The spanning tree's edges ``(lo, hi)`` from the parent of every point."""
    return {(min(int(u), v), max(int(u), v)) for v, u in enumerate(parents) if u >= 0}


def _identity_distances(margins: np.ndarray) -> np.ndarray:
    """Per edge, a distance matrix whose one-to-one matching is the identity (distance 1) with every rival at
    ``margin`` times that: the edge's certainty (second-best over best) is exactly ``margin``."""
    d = np.repeat(np.asarray(margins, dtype=float)[:, None, None], N_MODES, axis=1).repeat(N_MODES, axis=2)
    d[:, np.arange(N_MODES), np.arange(N_MODES)] = 1.0
    return d


def test_spanning_tree_leaves_out_the_least_certain_edge() -> None:
    # Every edge of a grid lies on a face (a cycle), so the maximum spanning tree by certainty never uses the
    # unique least certain edge; a minimum tree always would.
    axes = {"mach": [0.5, 0.7, 0.9], "altitude": [0.0, 9000.0]}
    al = align_modes(modal_set(axes))
    g = al.grid
    edges = g.edges()
    margins = np.full(len(edges), 10.0)
    weakest = 3
    margins[weakest] = 1.2
    res = align_modes(list(al.models), grid=g, sigma=al.sigma, distances=_identity_distances(margins))
    tree = _tree_edges(res.parents)
    assert len(tree) == g.size - 1
    assert (int(edges[weakest, 0]), int(edges[weakest, 1])) not in tree
    # the identity matchings compose to the identity round every face
    assert res.inconsistent_faces == ()
    np.testing.assert_array_equal(res.permutations, np.tile(np.arange(N_MODES), (g.size, 1)))
    np.testing.assert_allclose(res.margins[1:], 10.0)


def test_spanning_tree_breaks_ties_by_edge_order() -> None:
    # Kruskal over the edges sorted by decreasing certainty, equal certainties in grid.edges() order (the
    # documented tie rule, which makes the tree independent of the sort algorithm): an independent
    # union-find over Python's stable sort gives the expected tree.
    axes = {"mach": [0.5, 0.6, 0.7, 0.8], "altitude": [0.0, 4500.0, 9000.0]}
    al = align_modes(modal_set(axes))
    g = al.grid
    edges = g.edges()
    margins = np.random.default_rng(3).choice([2.0, 3.0, 5.0], size=len(edges))
    res = align_modes(list(al.models), grid=g, sigma=al.sigma, distances=_identity_distances(margins))
    root = list(range(g.size))

    def find(i: int) -> int:
        return i if root[i] == i else find(root[i])

    expected = set()
    for e in sorted(range(len(edges)), key=lambda k: -margins[k]):
        a, b = find(int(edges[e, 0])), find(int(edges[e, 1]))
        if a != b:
            root[b] = a
            expected.add((int(edges[e, 0]), int(edges[e, 1])))
    assert _tree_edges(res.parents) == expected


def test_an_inconsistent_face_is_described_exactly() -> None:
    # 3 x 2 grid; the boundary edge 2-4 (mach index 1 -> 2 at altitude index 0) prefers a swap of modes 0 and 1
    # by the thinnest margin of the grid, so the tree leaves it out and its only face, the cell at (1, 0),
    # reports exactly those modes, its corners in cycle order (i00, i10, i11, i01).
    axes = {"mach": [0.5, 0.7, 0.9], "altitude": [0.0, 9000.0]}
    al = align_modes(modal_set(axes))
    g = al.grid
    edges = g.edges()
    dist = _identity_distances(np.full(len(edges), 10.0))
    target = next(e for e, (i, j, _a) in enumerate(edges) if (i, j) == (2, 4))
    dist[target, 0, 0] = dist[target, 1, 1] = 1.01
    dist[target, 0, 1] = dist[target, 1, 0] = 1.0
    res = align_modes(list(al.models), grid=g, sigma=al.sigma, distances=dist)
    assert (2, 4) not in _tree_edges(res.parents)
    assert res.inconsistent_faces == ({"axes": ["mach", "altitude"], "cell": [1, 0], "points": [2, 4, 5, 3],
                                       "modes": [0, 1]},)


def _pair_loop_set(r: float) -> tuple[ModelSet, list[tuple[np.ndarray, np.ndarray]]]:
    """A 2 x 2 set of one complex pair whose input shape ``beta = (1, r e^{j phi})`` steps by a quarter turn of
    ``phi`` from corner to corner round the cell, with output shape ``gamma = conj(beta)`` (equal norms at every
    point, so the modal form's balancing scales every point alike), and a real mode below the pair's frequency at
    point 0 only (so each point's own, frequency, order of the two kinds is not point 0's).  Random dense basis
    at every point.  Returns the set and each point's ``(beta, gamma)`` of the pair."""
    rng = np.random.default_rng(5)
    grid = ParameterGrid({"x": [0.0, 1.0], "y": [0.0, 1.0]})
    quarter = {(0, 0): 0, (1, 0): 1, (1, 1): 2, (0, 1): 3}
    models, shapes = [], []
    for px, py in grid.points:
        beta = np.array([1.0, r * np.exp(0.5j * np.pi * quarter[(int(px), int(py))])])
        gamma = np.conj(beta)
        # rows [2 Re beta; -2 Im beta] and columns [Re gamma, Im gamma] of the block [[s, w], [-w, s]]
        b = np.vstack([2.0 * beta.real, -2.0 * beta.imag, [0.7, 0.4]])
        c = np.column_stack([gamma.real, gamma.imag, [0.5, -0.6]])
        real = -3.0 if px == py == 0 else -12.0  # |lambda| of the pair: 8.02
        a = np.array([[-0.5, 8.0, 0.0], [-8.0, -0.5, 0.0], [0.0, 0.0, real]])
        t = np.eye(3) + 0.3 * rng.normal(size=(3, 3))
        ti = np.linalg.inv(t)
        models.append(StateSpaceModel(t @ a @ ti, t @ b, c @ ti))
        shapes.append((beta, gamma))
    return ModelSet.on_grid(grid, models), shapes


@pytest.mark.parametrize("r", [0.6, 0.7])
def test_a_complex_pair_twists_a_face_when_its_loop_phase_exceeds_a_quarter_turn(r: float) -> None:
    # Closed form, from the shapes as built (not from the modal form): the best factor of an edge (i, j) is
    # conj(z)/|z|, z = 4 beta_i^H beta_j + conj(gamma_i^H gamma_j); their product round the cell does not depend
    # on the points' bases.  Each edge turns by atan(r^2) here, every neighbour overlap has a positive real part:
    # 4 atan(0.36) = 79.6 degrees (not twisted) at r = 0.6 and 4 atan(0.49) = 104.2 degrees (twisted) at r = 0.7,
    # either side of the quarter turn.  A sign rule (a real mode's) sees no turn on any edge.
    ms, shapes = _pair_loop_set(r)
    (_axes, corners), = ms.grid.faces()
    turn = 1.0 + 0.0j
    for a, b in zip(corners, (*corners[1:], corners[0]), strict=True):
        (ba, ga), (bb, gb) = shapes[a], shapes[b]
        z = 4.0 * np.vdot(ba, bb) + np.conj(np.vdot(ga, gb))
        assert z.real > 0
        turn *= np.conj(z) / abs(z)
    twisted = abs(np.angle(turn)) > np.pi / 2
    assert twisted == (r > 0.65)
    al = align_modes(ms)
    assert al.inconsistent_faces == ()
    assert [list(mm.block_sizes) for mm in modal_form_set(ms)] == [[1, 2]] + [[2, 1]] * 3
    pair = al.models[0].block_sizes.index(2)  # aligned order: point 0's
    want = [{"axes": ["x", "y"], "cell": [0, 0], "points": list(corners), "modes": [pair]}] if twisted else []
    assert list(al.twisted_faces) == want
