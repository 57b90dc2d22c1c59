"""Modal canonical form, eq. (2)-(3): invariants, normalisation, edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from lpv_model_server import ModalFormError, StateSpaceModel, frequency_response, modal_form, modal_form_set
from lpv_model_server.modal import block_to_complex


def test_transfer_function_unchanged_and_block_structure(smooth_set) -> None:
    ms, _ = smooth_set(p=3, m=8, real_modes=2)
    omega = np.logspace(-1, 3, 200)
    for mm, orig in zip(modal_form_set(ms), ms.models, strict=True):
        g0 = frequency_response(orig, omega)
        g1 = frequency_response(mm.model, omega)
        assert np.max(np.abs(g1 - g0)) <= 1e-10 * np.max(np.abs(g0))
        a = mm.model.a
        off = a.copy()
        for j, size in enumerate(mm.block_sizes):
            s = mm.block(j)
            blk = a[s, s]
            if size == 2:
                assert blk[0, 0] == blk[1, 1] and blk[0, 1] == -blk[1, 0] and blk[0, 1] > 0
            off[s, s] = 0
        off[: mm.n_rigid, : mm.n_rigid] = 0
        assert np.all(off == 0)
        assert mm.block_sizes.count(1) == 2 and mm.block_sizes.count(2) == 8
        assert np.all(np.diff(np.abs(mm.eigenvalues)) >= 0)


def test_rigid_partition_in_physical_coordinates(smooth_set) -> None:
    ms, _ = smooth_set(p=2, m=4)
    mm = modal_form(ms[0], rigid_states=(0, 1))
    np.testing.assert_allclose(mm.transform[[0, 1], :2], np.eye(2), atol=1e-12)
    assert mm.model.state_names[:2] == ("x0", "x1")
    assert mm.n_rigid == 2 and mm.rigid_eigenvalues.size == 2


def test_normalisation_balances_input_and_output_and_is_deterministic(smooth_set) -> None:
    ms, _ = smooth_set(p=2, m=5)
    mm = modal_form(ms[0], rigid_states=(0, 1))
    bw = np.hstack([mm.model.b, mm.model.e])
    for j in range(mm.n_modes):
        s = mm.block(j)
        assert np.linalg.norm(bw[s]) == pytest.approx(np.linalg.norm(mm.model.c[:, s]), rel=1e-10)
        beta, _ = block_to_complex(bw[s], mm.model.c[:, s])
        assert abs(np.angle(np.sum(beta**2))) < 1e-8  # rotation: sum(beta^2) real positive
        row = bw[s][0]
        assert row[np.argmax(np.abs(row))] > 0
    # Invariance: a similarity transform of the physical model gives the same modal form.
    rng = np.random.default_rng(2)
    n = ms[0].n_states
    t = np.eye(n) + 0.2 * rng.standard_normal((n, n))
    t[:2, :] = np.eye(n)[:2]  # keep the rigid states themselves
    ti = np.linalg.inv(t)
    m = ms[0]
    other = modal_form(StateSpaceModel(ti @ m.a @ t, ti @ m.b, m.c @ t, None, ti @ m.e), rigid_states=(0, 1))
    np.testing.assert_allclose(other.model.b[2:], mm.model.b[2:], atol=1e-8)
    np.testing.assert_allclose(other.model.c[:, 2:], mm.model.c[:, 2:], atol=1e-8)


def test_repeated_eigenvalue_is_refused_with_location() -> None:
    a = np.diag([-1.0, -1.0, -3.0])
    m = StateSpaceModel(a, np.ones((3, 1)), np.ones((1, 3)))
    with pytest.raises(ModalFormError, match=r"grid point 4: eigenvalue -1 is repeated"):
        modal_form(m, where="grid point 4: ")


def test_defective_eigenvalue_is_refused() -> None:
    a = np.array([[-1.0, 1.0], [0.0, -1.0]])
    with pytest.raises(ModalFormError, match=r"defective|repeated"):
        modal_form(StateSpaceModel(a, np.ones((2, 1)), np.ones((1, 2))))


def test_set_errors_name_the_grid_point(smooth_set) -> None:
    ms, _ = smooth_set(p=3, m=2, rigid=False)
    bad = StateSpaceModel(np.diag([-1.0, -1.0, -2.0, -3.0]), ms[0].b, ms[0].c, None, ms[0].e)
    from lpv_model_server import ModelSet

    broken = ModelSet(ms.parameter, (ms[0], bad, ms[2]))
    with pytest.raises(ModalFormError, match=r"grid point 1 \(mach 0\.69\)"):
        modal_form_set(broken)
