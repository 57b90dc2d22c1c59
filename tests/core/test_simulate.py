"""Time and frequency responses against python-control."""

from __future__ import annotations

import control
import numpy as np
import pytest

from lpv_model_server import (
    InvalidValueError,
    StateSpaceModel,
    forced_response,
    frequency_response,
    impulse_response,
    initial_response,
    one_minus_cosine_gust,
    step_response,
    time_grid,
)


@pytest.fixture
def model() -> StateSpaceModel:
    # Seeded (control.rss draws from numpy's global random state, which made this model depend on
    # the tests run before it: one in a few dozen such draws is ill conditioned enough that no
    # double-precision evaluation, python-control's included, agrees to 1e-10 elementwise).
    rng = np.random.default_rng(8)
    a = rng.standard_normal((10, 10)) / np.sqrt(10)
    a -= (np.max(np.linalg.eigvals(a).real) + 0.2) * np.eye(10)
    return StateSpaceModel(a, rng.standard_normal((10, 2)), rng.standard_normal((3, 10)),
                           0.1 * rng.standard_normal((3, 2)), rng.standard_normal((10, 1)))


def ref_sys(m: StateSpaceModel, *, d: bool = True) -> control.StateSpace:
    return control.ss(m.a, m.b, m.c, m.d if d else 0 * m.d)


def test_step_and_impulse_match_python_control(model: StateSpaceModel) -> None:
    t = time_grid(4.0, 0.01)
    y = step_response(model, t, inputs="control")
    ref = np.moveaxis(control.step_response(ref_sys(model), t).outputs, -1, 0)
    np.testing.assert_allclose(y, ref, atol=1e-9 * np.abs(ref).max())
    yi = impulse_response(model, t, inputs="control")
    ref = np.moveaxis(control.impulse_response(ref_sys(model, d=False), t).outputs, -1, 0)
    np.testing.assert_allclose(yi, ref, atol=1e-9 * np.abs(ref).max())
    assert impulse_response(model, t).shape == (t.size, 3, 3)


def test_forced_and_initial_match_python_control(model: StateSpaceModel) -> None:
    t = time_grid(3.0, 0.005)
    u = np.column_stack([np.sin(5 * t), np.cos(2 * t)])
    w = one_minus_cosine_gust(t, amplitude=2.0, duration=0.5)
    x0 = np.linspace(-1, 1, 10)
    y = forced_response(model, t, u, w=w[:, None], x0=x0)
    sys = control.ss(model.a, np.hstack([model.b, model.e]), model.c, np.hstack([model.d, np.zeros((3, 1))]))
    ref = control.forced_response(sys, t, np.vstack([u.T, w]), X0=x0).outputs.T
    np.testing.assert_allclose(y, ref, atol=1e-8 * np.abs(ref).max())
    yi = initial_response(model, t, x0)
    ref = control.initial_response(ref_sys(model), t, x0).outputs.T
    np.testing.assert_allclose(yi, ref, atol=1e-9 * np.abs(ref).max())


def test_frequency_response_matches_evaluation(model: StateSpaceModel) -> None:
    w = np.logspace(-2, 2, 30)
    g = frequency_response(model, w, inputs="control")
    ref = np.moveaxis(ref_sys(model)(1j * w), -1, 0)
    np.testing.assert_allclose(g, ref, rtol=1e-10)


def test_nearly_defective_model_uses_exact_fallback() -> None:
    a = np.array([[-1.0, 1.0], [0.0, -1.0]])  # a Jordan block: eigenbasis is singular
    m = StateSpaceModel(a, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    t = time_grid(5.0, 0.01)
    # Closed form: y(t) = t e^{-t} for the impulse; the step is 1 - (1 + t) e^{-t}.
    np.testing.assert_allclose(impulse_response(m, t)[:, 0, 0], t * np.exp(-t), atol=1e-12)
    np.testing.assert_allclose(step_response(m, t)[:, 0, 0], 1 - (1 + t) * np.exp(-t), atol=1e-12)
    g = frequency_response(m, [2.0])
    assert g[0, 0, 0] == pytest.approx(1 / (2j + 1) ** 2)


def test_bad_time_grids(model: StateSpaceModel) -> None:
    with pytest.raises(InvalidValueError, match="start at 0"):
        step_response(model, np.array([0.1, 0.2]))
    with pytest.raises(InvalidValueError, match="uniformly"):
        step_response(model, np.array([0.0, 0.1, 0.3]))
    with pytest.raises(InvalidValueError):
        time_grid(1.0, 0.0)
    with pytest.raises(InvalidValueError, match="finite"):
        forced_response(model, time_grid(0.1, 0.05), np.full((3, 2), np.nan))


def test_gust_shape() -> None:
    t = time_grid(1.0, 0.25)
    np.testing.assert_allclose(one_minus_cosine_gust(t, amplitude=4.0, duration=0.5), [0, 4, 0, 0, 0], atol=1e-12)
