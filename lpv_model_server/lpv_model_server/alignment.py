"""Modal alignment over the grid: Algorithm 1 and eq. (12) of Al-Jiboory et al. (2017).

Point 0 keeps its modes in natural-frequency order.  Walking along the grid,
the modes of point ``i + 1`` are matched to the already aligned modes of
point ``i`` by the sigma-shifted H2 or Hinf distance of eq. (12), permuted
accordingly, and each block's remaining basis freedom (a scaled rotation of a
complex pair, the sign of a real mode) is matched to its neighbour's, so that
the aligned matrices vary smoothly and can be interpolated elementwise.

Two matching strategies:

``"assignment"`` (default)
    The one-to-one assignment minimising the sum of distances
    (``scipy.optimize.linear_sum_assignment``, the Hungarian method).
``"greedy"``
    The paper's sequential matching: mode ``j = 0, 1, ...`` of point ``i``
    takes the nearest mode of point ``i + 1`` not yet taken.  (Algorithm 1 is
    only a figure in the paper; a pure row-wise arg-min could assign one
    mode twice, so each match removes the chosen mode.)

Real (1x1) modes, such as aerodynamic lag roots and divergence, follow one of two rules:

``"distance"``
    Matched by eq. (12) like the complex pairs (Algorithm 1 as in the paper).  Where a strongly
    observable real root moves through weakly observable ones (the divergence root of the
    default aircraft passing its lag roots), the distance follows the mode's character from one
    eigenvalue branch to the next.
``"order"``
    Matched by the order of their eigenvalues: the ``k``-th largest real eigenvalue at one point
    to the ``k``-th largest at its neighbour.  Two real eigenvalues of a real matrix family do
    not pass through each other generically: where they meet they become a complex pair (which
    alignment refuses as mode veering), otherwise they veer apart.  So the order is a labelling
    that is continuous along every path of the grid, and consistent around every face by
    construction, which eq. (12) is not for weakly observable real modes: their distances are
    all about the size of their residues and do not tell them apart (on the gtm-like-envelope
    set, 16 faces among the lag roots were inconsistent under ``"distance"``, none under
    ``"order"``).
``"auto"`` (default) takes ``"distance"`` on a grid whose graph is a path or a tree (1-D: no
faces, the paper's algorithm unchanged) and ``"order"`` on a grid with faces (two or more axes
of two or more values).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from ._blas import single_blas_thread
from .distributed import IN_PROCESS, Executor
from .errors import AlignmentError, InvalidValueError
from .modal import ModalModel, modal_form_set
from .mode_names import ModeNaming, name_aligned_modes
from .model import ModelSet, StateSpaceModel
from .norms import Inputs, Metric, block_offsets, input_columns, modal_block_vectors, mode_distance_matrix
from .parameter_grid import ParameterGrid

__all__ = ["AlignmentResult", "align_modes", "auto_sigma", "edge_distances", "permute_modes", "with_mode_names"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
Strategy = Literal["assignment", "greedy"]
RealModes = Literal["auto", "distance", "order"]

#: A match is flagged ambiguous when the second-best distance is below this multiple of the best.
AMBIGUITY_RATIO = 1.5


@dataclass(frozen=True, eq=False)
class AlignmentResult:
    """Result of :func:`align_modes`.

    Attributes
    ----------
    models : tuple of ModalModel
        Aligned modal models, one per grid point.
    parameter : ndarray (p,)
    permutations : ndarray of int, shape (p, m)
        ``permutations[i, j]`` is the index (in point ``i``'s own frequency
        order) of the mode that became aligned mode ``j``.
    eigenvalues : ndarray of complex, shape (p, m)
        Aligned eigenvalues (``Im >= 0``), rad/s.
    costs : ndarray, shape (p, m)
        Distance eq. (12) of each aligned mode to its match at the parent point (0 at point 0;
        on a 1-D grid the parent is the previous point).
    margins : ndarray, shape (p, m)
        Second-best over best distance of that match (``inf`` at point 0).
    ambiguous : ndarray of bool, shape (p, m)
        ``margins < ambiguity_ratio``.
    metric : str
    sigma : float
        The shift used (rad/s).
    sigma_auto : bool
        Whether ``sigma`` was chosen automatically.
    strategy : str
    grid : ParameterGrid
        The grid of the points (flat order of ``models``).
    parents : ndarray of int, shape (p,)
        The point each point was aligned to (its parent in the spanning tree), -1 at point 0.
    inconsistent_faces : tuple of dict
        The elementary faces whose matchings do not compose to the identity: ``{"axes": [r, s],
        "cell": multi-index of the lowest corner, "points": the four flat numbers in cycle order,
        "modes": aligned modes that do not come back to themselves}``.  Empty on a 1-D grid.
    real_modes : str
        The rule the real (1x1) modes were matched by, ``"distance"`` or ``"order"`` (module docstring).
    twisted_faces : tuple of dict
        The elementary faces (same keys) around which a mode's shape turns round: its best basis
        matches on the four edges compose to a sign flip (real mode) or a turn beyond 90 degrees
        (complex pair), so that no choice of bases matches all four; that mode's interpolation
        inside the cell is unreliable.  A warning, not an alignment error.  Empty on a 1-D grid.
    naming : ModeNaming or None
        The names of the aligned modes (:func:`with_mode_names`); ``None`` until named.
    """

    models: tuple[ModalModel, ...]
    parameter: FloatArray
    permutations: NDArray[np.intp]
    eigenvalues: NDArray[np.complex128]
    costs: FloatArray
    margins: FloatArray
    ambiguous: NDArray[np.bool_]
    metric: str
    sigma: float
    sigma_auto: bool
    strategy: str
    grid: ParameterGrid | None = None
    parents: NDArray[np.intp] | None = None
    inconsistent_faces: tuple[dict[str, object], ...] = ()
    real_modes: str = "distance"
    twisted_faces: tuple[dict[str, object], ...] = ()
    naming: ModeNaming | None = None

    @property
    def n_modes(self) -> int:
        """Number of aeroelastic modes ``m``."""
        return int(self.permutations.shape[1])


def aligned_models(aligned: AlignmentResult | Sequence[ModalModel],
                   sigma: float | None) -> tuple[tuple[ModalModel, ...], float]:
    """The aligned models and the shift to use: the given ``sigma``, else the alignment's (0 for bare models)."""
    if isinstance(aligned, AlignmentResult):
        return aligned.models, aligned.sigma if sigma is None else float(sigma)
    return tuple(aligned), 0.0 if sigma is None else float(sigma)


def auto_sigma(models: Sequence[ModalModel]) -> float:
    """Shift strictly greater than the largest positive modal real part over the set.

    ``sigma = 1.25 max(Re lambda)`` when some aeroelastic eigenvalue has a
    positive real part, else ``0`` (every mode is stable and the plain norms
    are defined).  The factor keeps the most unstable mode's shifted H2 norm
    finite and well conditioned.
    """
    top = max((float(np.max(m.eigenvalues.real)) for m in models if m.n_modes), default=0.0)
    return 1.25 * top if top > 0 else 0.0


def _block_state_index(mm: ModalModel, order: NDArray[np.intp]) -> NDArray[np.intp]:
    """State indices of the rigid partition followed by the blocks of ``order``."""
    sizes = np.asarray(mm.block_sizes, dtype=np.intp)[order]
    starts = block_offsets(mm)[order]
    total = int(sizes.sum())
    ends = np.cumsum(sizes)
    shift = np.repeat(starts - (ends - sizes), sizes)
    return np.concatenate([np.arange(mm.n_rigid, dtype=np.intp), np.arange(total, dtype=np.intp) + shift])


def _state_names(mm: ModalModel, sizes: Sequence[int]) -> tuple[str, ...]:
    names = list(mm.model.state_names[: mm.n_rigid])
    for k, size in enumerate(sizes):
        names += [f"mode{k}_re", f"mode{k}_im"] if size == 2 else [f"mode{k}"]
    return tuple(names)


def _frozen(arr: NDArray[np.float64]) -> NDArray[np.float64]:
    arr.setflags(write=False)
    return arr


def _rebuild(mm: ModalModel, order: NDArray[np.intp], a: FloatArray, bw: FloatArray, c: FloatArray) -> ModalModel:
    """Modal model with blocks in ``order`` and the (already permuted) arrays ``A``, ``[B E]``, ``C``."""
    m = mm.model
    sizes = [mm.block_sizes[int(j)] for j in order]
    names = _state_names(mm, sizes)
    nu = m.n_inputs
    b, e = np.ascontiguousarray(bw[:, :nu]), np.ascontiguousarray(bw[:, nu:])
    if names == m.state_names:
        # Arrays built here from validated ones (finite, float64, right shapes).
        new = StateSpaceModel._trusted(_frozen(a), _frozen(b), _frozen(c), m.d, _frozen(e), m)
    else:
        new = StateSpaceModel(a, b, c, m.d, e, state_names=names, input_names=m.input_names,
                              disturbance_names=m.disturbance_names, output_names=m.output_names)
    return mm.with_model(new, block_sizes=sizes, eigenvalues=mm.eigenvalues[order])


def permute_modes(mm: ModalModel, order: Sequence[int]) -> ModalModel:
    """Reorder the aeroelastic blocks of a modal model (the rigid partition stays first)."""
    perm = np.asarray(order, dtype=np.intp).reshape(-1)
    idx = _block_state_index(mm, perm)
    m = mm.model
    bw = np.hstack([m.b, m.e])[idx] if m.n_disturbances else m.b[idx]
    return _rebuild(mm, perm, m.a[np.ix_(idx, idx)], bw, m.c[:, idx])


def _match_factors(rbeta: ComplexArray, rgamma: ComplexArray, beta: ComplexArray, gamma: ComplexArray,
                   two: NDArray[np.bool_]) -> ComplexArray:
    """The factor of each block's basis (last-but-one axis; any leading axes) nearest the reference's:
    ``conj(z) / |z|`` for a complex pair, the sign for a real mode (see :func:`_matched_vectors`)."""
    bdot = np.einsum("...ji,...ji->...j", rbeta.conj(), beta)
    gdot = np.einsum("...ji,...ji->...j", rgamma.conj(), gamma)
    z = 4.0 * bdot + np.conj(gdot)
    absz = np.abs(z)
    rot = np.where(absz > 0, np.conj(z) / np.where(absz > 0, absz, 1.0), 1.0)
    return np.where(two, rot, np.where((bdot + gdot).real < 0, -1.0, 1.0))


def _matched_vectors(rbeta: ComplexArray, rgamma: ComplexArray, beta: ComplexArray, gamma: ComplexArray,
                     two: NDArray[np.bool_]) -> tuple[ComplexArray, ComplexArray]:
    """Rotate (complex pair) or flip (real mode) each block's vectors towards the reference's.

    Minimises ``||[B_j E_j]' - [B_j E_j]_ref||_F^2 + ||C_j' - C_j,ref||_F^2`` over the
    block's rotation ``theta`` (``beta' = e^{j theta} beta``, ``gamma' = e^{-j theta} gamma``) or
    sign, for all blocks at once.  The rows of ``[B_j E_j]`` are ``2 Re beta`` and ``-2 Im beta``
    and the columns of ``C_j`` ``Re gamma`` and ``Im gamma``, so the cost is a constant minus
    ``2 Re(e^{j theta} z)`` with ``z = 4 beta_ref^H beta + conj(gamma_ref^H gamma)``: minimal at
    ``e^{j theta} = conj(z) / |z|`` (any ``theta`` when ``z = 0``).  The block's scale stays as
    fixed by the modal-form normalisation.  For a real mode: the sign of
    ``Re(beta_ref^H beta + gamma_ref^H gamma)`` (its row and column are ``sqrt(2)`` times the vectors).
    """
    f = _match_factors(rbeta, rgamma, beta, gamma, two)
    return beta * f[:, None], gamma * np.conj(f)[:, None]


def _blocks_to_arrays(mm: ModalModel, order: NDArray[np.intp], beta: ComplexArray,
                      gamma: ComplexArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``A``, ``[B E]`` and ``C`` of ``mm`` with blocks in ``order`` and block vectors ``beta``, ``gamma``
    (inverse of :func:`.block_to_complex` for all blocks at once)."""
    m = mm.model
    idx = _block_state_index(mm, order)
    nr = mm.n_rigid
    sizes = np.asarray(mm.block_sizes, dtype=np.intp)[order]
    two = sizes == 2
    offs = np.empty(sizes.size, dtype=np.intp)
    if sizes.size:
        offs[0] = nr
        np.cumsum(sizes[:-1], out=offs[1:])
        offs[1:] += nr
    o2, o1 = offs[two], offs[~two]
    n = m.n_states
    bw = np.empty((n, m.n_inputs + m.n_disturbances))
    bw[:nr, : m.n_inputs] = m.b[:nr]
    bw[:nr, m.n_inputs:] = m.e[:nr]
    bw[o2] = 2.0 * beta[two].real
    bw[o2 + 1] = -2.0 * beta[two].imag
    bw[o1] = beta[~two].real * np.sqrt(2.0)
    c = np.empty((m.n_outputs, n))
    c[:, :nr] = m.c[:, :nr]
    c[:, o2] = gamma[two].real.T
    c[:, o2 + 1] = gamma[two].imag.T
    c[:, o1] = (gamma[~two].real * np.sqrt(2.0)).T
    return m.a[np.ix_(idx, idx)], bw, c


def _by_order(perm: NDArray[np.intp], ref: _ModeData, ref_order: NDArray[np.intp], own: _ModeData,
              own_order: NDArray[np.intp]) -> NDArray[np.intp]:
    """``perm`` with its real modes re-matched by rank: the ``k``-th largest real eigenvalue of ``ref``
    (modes in ``ref_order``) to the ``k``-th largest of ``own`` (modes in ``own_order``).

    ``perm[j]`` is the position in ``own_order`` of the mode matched to ``ref``'s ``j``-th; the
    complex pairs keep their match.  Ties keep the given order (stable sort).
    """
    out = perm.copy()
    ref_lam, own_lam = ref[0][ref_order].real, own[0][own_order].real
    rows = np.flatnonzero(ref[3][ref_order] == 1)
    cols = np.flatnonzero(own[3][own_order] == 1)
    out[rows[np.argsort(-ref_lam[rows], kind="stable")]] = cols[np.argsort(-own_lam[cols], kind="stable")]
    return out


def _assign(dist: FloatArray, strategy: Strategy, where: str) -> NDArray[np.intp]:
    m = dist.shape[0]
    if strategy == "assignment":
        finite = np.where(np.isfinite(dist), dist, 1e300)
        rows, cols = scipy.optimize.linear_sum_assignment(finite)
        perm = np.empty(m, dtype=np.intp)
        perm[rows] = cols
    elif strategy == "greedy":
        perm = np.empty(m, dtype=np.intp)
        free = np.ones(m, dtype=bool)
        for j in range(m):
            k = int(np.argmin(np.where(free, dist[j], np.inf)))
            perm[j] = k
            free[k] = False
    else:
        raise InvalidValueError(f"strategy={strategy!r}; expected 'assignment' or 'greedy'")
    bad = ~np.isfinite(dist[np.arange(m), perm])
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise AlignmentError(f"{where}aligned mode {j} has no mode of the same kind (complex pair / real) to "
                             "match: a mode changes between oscillatory and real (mode veering, not supported)")
    return perm


@single_blas_thread
def edge_distances(first: ModalModel, second: ModalModel, *, metric: Metric = "h2", sigma: float,
                   inputs: Inputs = "all", tol: float = 1e-8) -> FloatArray:
    """Eq. (12) distances between every mode of ``first`` (rows) and of ``second`` (columns).

    One grid edge's work in :func:`align_modes`, a plain function of two modal models (each in
    its own mode order) so that it can run anywhere (a process pool, a Dask task).  The distance
    of two modes does not depend on their blocks' bases, so it can be computed before alignment.

    Returns
    -------
    ndarray, shape (m, m)
        ``inf`` where the two modes are of different kinds (complex pair / real).
    """
    cols = input_columns(first, inputs)
    return _distances(_mode_data(first), _mode_data(second), cols, metric=metric, sigma=sigma, tol=tol)


_ModeData = tuple[ComplexArray, ComplexArray, ComplexArray, NDArray[np.intp]]


def _mode_data(mm: ModalModel) -> _ModeData:
    """Eigenvalues, input rows ``[B E]`` and output columns (complex, per mode) and block sizes of a point."""
    beta, gamma = modal_block_vectors(mm)
    return np.asarray(mm.eigenvalues, dtype=complex), beta, gamma, np.asarray(mm.block_sizes, dtype=np.intp)


def _distances(first: _ModeData, second: _ModeData, cols: slice, *, metric: Metric, sigma: float,
               tol: float) -> FloatArray:
    (l1, b1, g1, s1), (l2, b2, g2, s2) = first, second
    return mode_distance_matrix(l1, g1, b1[:, cols], s1, l2, g2, b2[:, cols], s2, metric=metric, sigma=sigma, tol=tol)


def _margins(dist: FloatArray, perm: NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
    """Best distance of each row's match and its second-best over best ratio (``inf`` when unrivalled)."""
    m = dist.shape[0]
    rows = np.arange(m)
    best = dist[rows, perm]
    others = dist.copy()
    others[rows, perm] = np.inf
    second = np.minimum(others.min(axis=1), others.min(axis=0)[perm]) if m > 1 else np.full(m, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        return best, np.where(best > 0, second / best, np.inf)


def _spanning_tree(p: int, edges: NDArray[np.intp], certainty: FloatArray) -> list[int]:
    """Indices of the edges of a maximum spanning tree by certainty (Kruskal; ties by edge order)."""
    root = list(range(p))

    def find(i: int) -> int:
        while root[i] != i:
            root[i] = root[root[i]]
            i = root[i]
        return i

    tree = []
    for e in np.argsort(-certainty, kind="stable"):
        a, b = find(int(edges[e, 0])), find(int(edges[e, 1]))
        if a != b:
            root[b] = a
            tree.append(int(e))
    return tree


def _walk(p: int, edges: NDArray[np.intp], tree: Sequence[int]) -> list[tuple[int, int, int]]:
    """``(parent, child, edge)`` of every point but the root 0, breadth first from point 0."""
    adj: dict[int, list[tuple[int, int]]] = {}
    for e in sorted(tree):
        i, j = int(edges[e, 0]), int(edges[e, 1])
        adj.setdefault(i, []).append((j, e))
        adj.setdefault(j, []).append((i, e))
    order, seen, queue = [], {0}, [0]
    for u in queue:
        for v, e in adj.get(u, []):
            if v not in seen:
                seen.add(v)
                queue.append(v)
                order.append((u, v, e))
    if len(seen) != p:  # pragma: no cover - a rectilinear grid graph is connected
        raise AlignmentError("the grid graph is not connected")
    return order


def _twisted_faces(grid: ParameterGrid, edges: NDArray[np.intp], data: Sequence[_ModeData],
                   perms: NDArray[np.intp]) -> list[dict[str, object]]:
    """Every elementary face around which some aligned mode's best basis matches compose to a turn.

    On each edge ``(i, j)`` the basis factor of ``j`` that best matches ``i``'s block (see
    :func:`_matched_vectors`) is ``conj(z) / |z|`` (a sign for a real mode).  Composed around a
    face, these factors do not depend on the points' own bases; far from 1 (a sign flip of a real
    mode, a turn beyond 90 degrees of a pair) they say that the mode's shape turns round inside
    the face (as where two real branches veer): no choice of bases matches it on all four edges,
    and its interpolation inside that cell is unreliable even where the permutations agree.
    """
    m = perms.shape[1]
    if not m or not len(edges):
        return []
    beta = np.stack([d[1][perms[i]] for i, d in enumerate(data)])
    gamma = np.stack([d[2][perms[i]] for i, d in enumerate(data)])
    two = data[0][3][perms[0]] == 2
    i, j = edges[:, 0], edges[:, 1]
    step = _match_factors(beta[i], gamma[i], beta[j], gamma[j], two)
    where = {(int(a), int(b)): e for e, (a, b, _x) in enumerate(edges)}
    out: list[dict[str, object]] = []
    for (r, s), corners in grid.faces():
        turn = np.ones(m, dtype=np.complex128)
        for a, b in zip(corners, (*corners[1:], corners[0]), strict=True):
            f = step[where[(a, b)]] if a < b else np.conj(step[where[(b, a)]])
            turn = turn * f
        bad = np.flatnonzero(np.abs(np.angle(turn)) > np.pi / 2)
        if bad.size:
            out.append({"axes": [grid.names[r], grid.names[s]], "cell": list(grid.multi_index(corners[0])),
                        "points": [int(c) for c in corners], "modes": [int(k) for k in bad]})
    return out


def _face_checks(grid: ParameterGrid, edges: NDArray[np.intp], dist: FloatArray, perms: NDArray[np.intp],
                 tree: set[int], strategy: Strategy, data: Sequence[_ModeData] | None) -> list[dict[str, object]]:
    """Every elementary face whose edge matchings, composed around it, are not the identity.

    On each edge the modes are matched again (``strategy``) with both points in aligned order; on a
    tree edge that matching is the identity by construction.  Going round the face (``i00 -> i10 ->
    i11 -> i01 -> i00``) the four matchings must compose to the identity: otherwise the aligned
    labels disagree on some edge of the face, and interpolation across it would mix modes.
    With ``data`` (the points' mode data: real modes matched by order), the real modes of each edge
    are matched by rank, as in the walk.
    """
    where = {(int(i), int(j)): e for e, (i, j, _a) in enumerate(edges)}
    aligned: dict[int, NDArray[np.intp]] = {}
    m = perms.shape[1]

    def match(i: int, j: int) -> NDArray[np.intp]:
        """Aligned mode at ``j`` matched to each aligned mode at ``i`` (``i``, ``j`` neighbours)."""
        lo, hi = (i, j) if i < j else (j, i)
        e = where[(lo, hi)]
        if e not in aligned:
            if e in tree:
                aligned[e] = np.arange(m, dtype=np.intp)
            else:
                d = dist[e][np.ix_(perms[lo], perms[hi])]
                aligned[e] = _assign(d, strategy, f"edge {lo}-{hi}: ")
                if data is not None:
                    aligned[e] = _by_order(aligned[e], data[lo], perms[lo], data[hi], perms[hi])
        fwd = aligned[e]
        if i < j:
            return fwd
        inv = np.empty(m, dtype=np.intp)
        inv[fwd] = np.arange(m, dtype=np.intp)
        return inv

    out: list[dict[str, object]] = []
    for (r, s), corners in grid.faces():
        cycle = np.arange(m, dtype=np.intp)
        for a, b in zip(corners, (*corners[1:], corners[0]), strict=True):
            cycle = match(a, b)[cycle]
        moved = np.flatnonzero(cycle != np.arange(m))
        if moved.size:
            out.append({"axes": [grid.names[r], grid.names[s]], "cell": list(grid.multi_index(corners[0])),
                        "points": [int(c) for c in corners], "modes": [int(k) for k in moved]})
    return out


@single_blas_thread
def align_modes(models: ModelSet | Sequence[ModalModel], *, metric: Metric = "h2", sigma: float | None = None,
                strategy: Strategy = "assignment", inputs: Inputs = "all",
                ambiguity_ratio: float = AMBIGUITY_RATIO, tol: float = 1e-8, grid: ParameterGrid | None = None,
                distances: ArrayLike | None = None, executor: Executor = IN_PROCESS,
                real_modes: RealModes = "auto") -> AlignmentResult:
    """Align the aeroelastic modes of every grid point, Algorithm 1 / eq. (12), over the grid graph.

    The distances of eq. (12) between every mode pair of every two neighbouring points (one step
    along one axis) are computed first (:func:`edge_distances`).  The points are then aligned
    along a spanning tree of the grid graph that follows the most certain matches: the tree of
    the largest weakest-link margins (second-best over best distance of an edge's one-to-one
    matching, minimised over its modes).  Point 0 keeps its modes in natural-frequency order;
    walking the tree breadth first, each point's modes are matched to the aligned modes of its
    parent (``strategy``), permuted, and each block's basis is matched to the parent's.  Finally
    every elementary face (four points around one cell in two axes) is checked: the matchings
    composed around it must be the identity; the faces where they are not are listed in
    :attr:`AlignmentResult.inconsistent_faces`.  On a 1-D grid the graph is a path: the walk is
    Algorithm 1's, point by point, and there are no faces.

    Parameters
    ----------
    models : ModelSet or sequence of ModalModel
        The set (brought into modal form first) or modal models in flat grid order.
    metric : {"h2", "hinf"}, keyword-only
        Distance of eq. (12): sigma-shifted H2 (eq. 8) or Hinf (eq. 10) norm.
    sigma : float, optional, keyword-only
        Shift (rad/s).  ``None`` chooses :func:`auto_sigma`; a given value must
        exceed every modal real part.
    strategy : {"assignment", "greedy"}, keyword-only
    inputs : {"control", "disturbance", "all"}, keyword-only
        Input channels of the modal transfer functions compared (default both
        ``u`` and ``w``).
    ambiguity_ratio : float, keyword-only
        Second-best / best distance ratio below which a match is flagged.
    tol : float, keyword-only
        Relative tolerance of the Hinf distances.
    grid : ParameterGrid, optional, keyword-only
        The grid of a sequence of modal models (default: the set's grid; for a sequence, a path
        over its order).
    distances : array_like, shape (E, m, m), optional, keyword-only
        The :func:`edge_distances` of every edge of ``grid.edges()``, in that order, when they were
        computed elsewhere; computed on ``executor`` otherwise.
    executor : Executor, keyword-only
        Where the modal forms (of a ModelSet) and the edges' distance matrices are computed, one
        call per point / edge (:mod:`.distributed`; in process by default).
    real_modes : {"auto", "distance", "order"}, keyword-only
        How the real (1x1) modes are matched (module docstring): by eq. (12), by the order of
        their eigenvalues, or (``"auto"``) by distance on a grid without faces and by order on one
        with faces.

    Returns
    -------
    AlignmentResult

    Raises
    ------
    AlignmentError
        If the points have different numbers or kinds of modes.
    InvalidValueError
        If a given ``sigma`` does not exceed every modal real part, or ``distances`` has the wrong shape.
    """
    modal = modal_form_set(models, executor=executor) if isinstance(models, ModelSet) else tuple(models)
    if not modal:
        raise AlignmentError("no grid points to align")
    m = modal[0].n_modes
    for i, mm in enumerate(modal):
        if mm.n_modes != m or sorted(mm.block_sizes) != sorted(modal[0].block_sizes):
            raise AlignmentError(
                f"grid point {i}: {mm.block_sizes.count(2)} complex pairs and {mm.block_sizes.count(1)} real modes "
                f"but grid point 0 has {modal[0].block_sizes.count(2)} and {modal[0].block_sizes.count(1)} "
                "(a mode changes between oscillatory and real: mode veering, not supported)")
    pg = models.grid if isinstance(models, ModelSet) else grid
    if pg is None:
        pg = ParameterGrid({"point": np.arange(len(modal), dtype=float)})
    if pg.size != len(modal):
        raise InvalidValueError(f"the grid has {pg.size} points but {len(modal)} models were given")
    if real_modes not in ("auto", "distance", "order"):
        raise InvalidValueError(f"real_modes={real_modes!r}; expected 'auto', 'distance' or 'order'")
    is_auto = sigma is None
    sig = auto_sigma(modal) if sigma is None else float(sigma)
    top = max(float(np.max(mm.eigenvalues.real)) if mm.n_modes else -np.inf for mm in modal)
    if _has_modes(modal) and not sig > top:
        raise InvalidValueError(f"sigma = {sig:g} does not exceed the largest modal real part {top:g} over the set")
    p = len(modal)
    edges = pg.edges()
    data = [_mode_data(mm) for mm in modal]
    if distances is None:
        input_columns(modal[0], inputs)  # a bad ``inputs`` is refused here, not in every task
        # From the modal models themselves: on a cluster they are where their modal forms were computed.
        dist = np.stack(executor.map(edge_distances, {"first": [modal[int(i)] for i, _j, _a in edges],
                                                      "second": [modal[int(j)] for _i, j, _a in edges]},
                                     stage="mode distances", metric=metric, sigma=sig, inputs=inputs, tol=tol)) \
            if len(edges) else np.zeros((0, m, m))
    else:
        dist = np.asarray(distances, dtype=float)
        if dist.shape != (len(edges), m, m):
            raise InvalidValueError(f"distances have shape {dist.shape} but should be ({len(edges)}, {m}, {m}) "
                                    "(one m x m matrix per grid edge)")
    is_tree = len(edges) == p - 1  # a 1-D path, or axes of one value: no faces
    rule = ("distance" if is_tree else "order") if real_modes == "auto" else real_modes
    by_order = rule == "order"
    if is_tree:  # nothing to choose
        tree = list(range(len(edges)))
    else:
        certainty = np.array([np.min(_margins(d, _assign(d, "assignment", ""))[1]) if m else np.inf for d in dist])
        tree = _spanning_tree(p, edges, certainty)
    perms = np.zeros((p, m), dtype=np.intp)
    perms[0] = np.arange(m)
    parents = np.full(p, -1, dtype=np.intp)
    costs = np.zeros((p, m))
    margins = np.full((p, m), np.inf)
    aligned: list[ModalModel | None] = [None] * p
    aligned[0] = modal[0]
    # Per point, the aligned block vectors [B E] rows and C columns (the basis its children match).
    vectors = {0: (data[0][1], data[0][2])}
    for u, v, e in _walk(p, edges, tree):
        where = f"{pg.describe(v)}: "
        cur = modal[v]
        d = dist[e] if u < v else dist[e].T  # rows: u's own modes, columns: v's own modes
        perm = _assign(d[perms[u]], strategy, where)
        if by_order:
            perm = _by_order(perm, data[u], perms[u], data[v], np.arange(m, dtype=np.intp))
        perms[v], parents[v] = perm, u
        costs[v], margins[v] = _margins(d[perms[u]], perm)
        _lam, beta, gamma, own_sizes = data[v]
        sizes = own_sizes[perm]
        pbeta, pgamma = vectors[u]
        vectors[v] = _matched_vectors(pbeta, pgamma, beta[perm], gamma[perm], sizes == 2)
        a, bw, c = _blocks_to_arrays(cur, perm, *vectors[v])
        aligned[v] = _rebuild(cur, perm, a, bw, c)
    done = tuple(mm for mm in aligned if mm is not None)
    faces = _face_checks(pg, edges, dist, perms, set(tree), strategy, data if by_order else None)
    eig = np.stack([mm.eigenvalues for mm in done]) if m else np.zeros((p, 0), dtype=complex)
    param = np.array([mm.parameter for mm in done])
    return AlignmentResult(done, param, perms, eig, costs, margins, margins < ambiguity_ratio,
                           metric, sig, is_auto, strategy, pg, parents, tuple(faces), rule,
                           tuple(_twisted_faces(pg, edges, data, perms)) if not is_tree else ())


def _has_modes(modal: Sequence[ModalModel]) -> bool:
    """Whether any model of the sequence has an aeroelastic mode."""
    return any(mm.n_modes for mm in modal)


def with_mode_names(result: AlignmentResult, point_names: Sequence[Sequence[str]] = ()) -> AlignmentResult:
    """The alignment with its modes named (:attr:`AlignmentResult.naming`).

    Aligned mode ``j`` gets the name of the mode it is at the first grid point, and where
    ``point_names`` has every point's names (each in that point's own modal-form order) the
    mode's character is checked along the grid; without names, ``"mode k (w rad/s)"``
    (:func:`~lpv_model_server.mode_names.name_aligned_modes`).
    """
    pg = result.grid if result.grid is not None else ParameterGrid(
        {"point": np.arange(len(result.models), dtype=float)})
    naming = name_aligned_modes(result.permutations, result.models[0], pg, point_names)
    return dataclasses.replace(result, naming=naming)
