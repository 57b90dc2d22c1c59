"""Responses at their edges: input validation messages, several disturbance channels, the exact fallback
of forced_response for a defective A, and the 1 - cos gust's parameter checks (closed forms)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lpv_model_server import (
    DimensionError,
    InvalidValueError,
    StateSpaceModel,
    forced_response,
    frequency_response,
    impulse_response,
    one_minus_cosine_gust,
    step_response,
    time_grid,
)


@pytest.fixture
def model() -> StateSpaceModel:
    """A seeded stable system with 2 control and 2 disturbance inputs."""
    rng = np.random.default_rng(31)
    a = rng.standard_normal((4, 4))
    a -= (np.max(np.linalg.eigvals(a).real) + 0.5) * np.eye(4)
    return StateSpaceModel(a, rng.standard_normal((4, 2)), rng.standard_normal((3, 4)), None,
                           rng.standard_normal((4, 2)))


def test_two_disturbance_channels_superpose(model: StateSpaceModel) -> None:
    t = time_grid(2.0, 0.01)
    w = np.column_stack([np.sin(3 * t), np.cos(2 * t)])
    both = forced_response(model, t, w=w)
    each = [forced_response(model, t, w=np.column_stack([w[:, 0], 0 * t])),
            forced_response(model, t, w=np.column_stack([0 * t, w[:, 1]]))]
    np.testing.assert_allclose(both, each[0] + each[1], rtol=1e-10, atol=1e-12)
    assert np.abs(each[1]).max() > 0.01


def test_bad_inputs_are_named(model: StateSpaceModel) -> None:
    t = time_grid(1.0, 0.1)
    k = t.size
    with pytest.raises(DimensionError, match=rf"u has shape \({k}, 3\) and w \({k}, 2\); expected \({k}, 2\) and "
                                             rf"\({k}, 2\)"):
        forced_response(model, t, np.zeros((k, 3)))
    with pytest.raises(DimensionError, match=rf"u has shape \({k}, 2\) and w \({k}, 1\)"):
        forced_response(model, t, w=np.zeros((k, 1)))
    with pytest.raises(InvalidValueError, match=r"^inputs u and w must be finite$"):
        forced_response(model, t, np.full((k, 2), np.nan))
    with pytest.raises(DimensionError, match=r"x0 has shape \(3,\) but should be \(4,\)"):
        forced_response(model, t, x0=np.zeros(3))


def test_forced_response_of_a_defective_a_uses_the_exact_fallback() -> None:
    # A Jordan block (no eigenbasis): the augmented-matrix-exponential path.  Closed form of
    # y = C x for x' = A x + b u with u = 1 from rest: y(t) = 1 - (1 + t) e^{-t}.
    a = np.array([[-1.0, 1.0], [0.0, -1.0]])
    m = StateSpaceModel(a, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    t = time_grid(5.0, 0.01)
    y = forced_response(m, t, np.ones((t.size, 1)))
    np.testing.assert_allclose(y[:, 0], 1 - (1 + t) * np.exp(-t), atol=1e-12)
    # And from an initial state: x0 = (0, 1) gives y = t e^{-t}.
    y0 = forced_response(m, t, x0=[0.0, 1.0])
    np.testing.assert_allclose(y0[:, 0], t * np.exp(-t), atol=1e-12)


@pytest.mark.parametrize(("amplitude", "duration"), [(1.0, 0.0), (1.0, -1.0), (1.0, np.inf), (np.inf, 1.0),
                                                     (np.nan, 1.0), (1.0, np.nan)])
def test_gust_parameters_are_checked(amplitude: float, duration: float) -> None:
    with pytest.raises(InvalidValueError, match=r"need a finite amplitude and duration > 0; got"):
        one_minus_cosine_gust([0.0, 0.1], amplitude=amplitude, duration=duration)


def test_gust_closed_form() -> None:
    # w(t) = A/2 (1 - cos(2 pi t / T)) on [0, T]: A at T/2, A/4 at T/6 (cos 60 deg = 1/2), 0 outside.
    t = np.array([-0.1, 0.0, 1.0 / 6.0, 0.5, 1.0, 1.1])
    np.testing.assert_allclose(one_minus_cosine_gust(t, amplitude=2.0, duration=1.0),
                               [0.0, 0.0, 0.5, 2.0, 0.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("lam", [0.0, -9e-5, -2e-3])
def test_slow_and_integrating_modes_match_their_closed_forms(lam: float) -> None:
    # x' = lam x + u, y = x.  Step from rest: y = (e^{lam t} - 1) / lam (t for lam = 0); a ramp u = t is
    # linear between samples, so first-order hold is exact: y = (e^{lam t} - 1 - lam t) / lam^2 (t^2 / 2).
    # With h = 0.01, lam h is 0, -9e-7 (both below the 1e-6 of the series branch) and -2e-5 (above it).
    m = StateSpaceModel(np.array([[lam]]), np.ones((1, 1)), np.ones((1, 1)))
    t = time_grid(20.0, 0.01)
    step = np.expm1(lam * t) / lam if lam else t
    # The ramp's closed form, summed as its series sum_{n >= 2} lam^(n-2) t^n / n! (|lam t| <= 0.04 here;
    # the difference form loses digits to cancellation).
    ramp = sum(lam ** (n - 2) * t**n / math.factorial(n) for n in range(2, 14))
    np.testing.assert_allclose(step_response(m, t)[:, 0, 0], step, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(forced_response(m, t, t[:, None])[:, 0], ramp, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(impulse_response(m, t)[:, 0, 0], np.exp(lam * t), rtol=1e-12)


def test_series_branch_is_exact_to_rounding_just_below_its_threshold() -> None:
    # |lam h| = 9.99e-7, just below the 1e-6 where the first-order-hold coefficients switch to their
    # Taylor series: their lh^2 terms change them by up to lh^2 / 6 = 1.7e-13 relative, so the series
    # must be right to its second order for the responses to match the closed forms (the step
    # (e^{lam t} - 1) / lam by expm1, the ramp as its series sum_{n >= 2} lam^(n-2) t^n / n!) to a
    # few units of rounding (2e-15; 11 steps of h = 1 s).
    lam = -9.99e-7
    m = StateSpaceModel(np.array([[lam]]), np.ones((1, 1)), np.ones((1, 1)))
    t = np.arange(11.0)
    ramp = sum(lam ** (n - 2) * t**n / math.factorial(n) for n in range(2, 8))
    np.testing.assert_allclose(step_response(m, t)[1:, 0, 0], np.expm1(lam * t[1:]) / lam, rtol=2e-15, atol=0)
    np.testing.assert_allclose(forced_response(m, t, t[:, None])[1:, 0], ramp[1:], rtol=2e-15, atol=0)


def test_two_samples_propagate_one_step() -> None:
    # One step of h: y(h) = (e^{lam h} - 1) / lam for a unit step, by the modal and the fallback paths.
    t = np.array([0.0, 0.5])
    lam = -2.0
    m = StateSpaceModel(np.array([[lam]]), np.ones((1, 1)), np.ones((1, 1)))
    assert forced_response(m, t, np.ones((2, 1)))[1, 0] == pytest.approx(np.expm1(lam * 0.5) / lam, rel=1e-13)
    jordan = StateSpaceModel(np.array([[-1.0, 1.0], [0.0, -1.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    assert forced_response(jordan, t, np.ones((2, 1)))[1, 0] == pytest.approx(1 - 1.5 * np.exp(-0.5), rel=1e-12)


def test_step_feedthrough_only_on_control_channels(model: StateSpaceModel) -> None:
    d = np.array([[1.0, -2.0], [0.5, 0.0], [0.0, 3.0]])
    m = StateSpaceModel(model.a, model.b, model.c, d, model.e)
    t = time_grid(1.0, 0.01)
    ctrl = step_response(m, t, inputs="control")
    dist = step_response(m, t, inputs="disturbance")
    np.testing.assert_array_equal(step_response(m, t, inputs="all"), np.concatenate([ctrl, dist], axis=2))
    # At t = 0, from rest, a step shows only the feedthrough: D for u, nothing for w.
    np.testing.assert_allclose(ctrl[0], d, atol=1e-15)
    np.testing.assert_allclose(dist[0], 0.0, atol=1e-15)


def test_initial_state_may_be_a_column(model: StateSpaceModel) -> None:
    t = time_grid(1.0, 0.1)
    x0 = np.arange(4.0)
    np.testing.assert_array_equal(forced_response(model, t, x0=x0[:, None]), forced_response(model, t, x0=x0))


@pytest.mark.parametrize(("t", "message"), [
    ([], r"^t must be a non-empty 1-D array of finite times$"),
    ([[0.0, 0.1]], r"^t must be a non-empty 1-D array of finite times$"),
    ([0.0, np.nan], r"^t must be a non-empty 1-D array of finite times$"),
    ([0.1, 0.2], r"^t must start at 0, starts at 0\.1$"),
    ([0.0, 0.0], r"^t must be uniformly spaced and increasing$"),
    ([0.0, 0.1, 0.2 + 1e-7], r"^t must be uniformly spaced and increasing$"),
])
def test_bad_time_grids_are_named(model: StateSpaceModel, t: list[float], message: str) -> None:
    with pytest.raises(InvalidValueError, match=message):
        step_response(model, t)


def test_a_single_sample_is_the_initial_value(model: StateSpaceModel) -> None:
    x0 = np.arange(4.0)
    np.testing.assert_allclose(forced_response(model, [0.0], x0=x0), (model.c @ x0)[None], rtol=1e-14)
    assert step_response(model, [0.0]).shape == (1, 3, 4)


def test_static_gain_model_without_states() -> None:
    d = np.array([[1.0, 2.0], [3.0, 4.0]])
    m = StateSpaceModel(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), d, np.zeros((0, 1)))
    t = time_grid(0.2, 0.1)
    np.testing.assert_array_equal(step_response(m, t, inputs="control"), np.broadcast_to(d, (3, 2, 2)))
    np.testing.assert_array_equal(frequency_response(m, [0.0, 5.0], inputs="all"),
                                  np.broadcast_to(np.hstack([d, np.zeros((2, 1))]), (2, 2, 3)))


def test_frequency_response_inputs_and_scalar_frequency(model: StateSpaceModel) -> None:
    w = 2.5
    g_all = frequency_response(model, w)
    assert g_all.shape == (1, 3, 4)
    ref = model.c @ np.linalg.solve(1j * w * np.eye(4) - model.a, model.e)
    np.testing.assert_allclose(frequency_response(model, w, inputs="disturbance")[0], ref, rtol=1e-12)
    np.testing.assert_array_equal(g_all[0, :, 2:], frequency_response(model, w, inputs="disturbance")[0])
    with pytest.raises(InvalidValueError, match=r"^inputs='both'; expected 'control', 'disturbance' or 'all'$"):
        frequency_response(model, w, inputs="both")  # type: ignore[arg-type]


def test_time_grid_edges() -> None:
    np.testing.assert_array_equal(time_grid(0.0, 0.1), [0.0])
    message = r"^need horizon >= 0 and dt > 0 \(finite\); got horizon=-1\.0, dt=0\.1$"
    with pytest.raises(InvalidValueError, match=message):
        time_grid(-1.0, 0.1)


def test_uniformity_tolerance_grows_with_the_horizon(model: StateSpaceModel) -> None:
    # Times accumulated in floating point over a long record carry absolute errors of order 1e-12 T:
    # 2e-10 s of jitter is accepted on a 1000 s record, refused on a 10 s one (h = 0.1 s in both).
    rng = np.random.default_rng(3)
    long_t = np.arange(10_001) * 0.1
    long_t[1:] += 2e-10 * rng.uniform(-1, 1, long_t.size - 1)
    assert forced_response(model, long_t).shape == (long_t.size, 3)
    short_t = np.arange(101) * 0.1
    short_t[1:] += 2e-10 * rng.uniform(-1, 1, short_t.size - 1)
    with pytest.raises(InvalidValueError, match="uniformly spaced"):
        forced_response(model, short_t)


def test_uniformity_tolerance_is_a_floor_of_1e_12_and_grows_with_the_last_time(model: StateSpaceModel) -> None:
    # A step may differ from the first one by 1e-9 h + 1e-12 max(1, |t_end|).  Both bounds are met from
    # either side by moving the last sample: on [0, 1] with h = 1e-4 the floor 1e-12 dominates (a
    # deviation of 1.5e-12 is refused); on [0, 2000] with h = 1 the bound is 1e-9 + 2e-12 * 1000 = 3e-9
    # (2.9995e-9 accepted; with the second-to-last time the bound would be 2.999e-9).
    fine = np.arange(10_001) * 1e-4
    fine[-1] += 1.5e-12
    with pytest.raises(InvalidValueError, match="uniformly spaced"):
        forced_response(model, fine)
    fine[-1] -= 1.0e-12
    assert forced_response(model, fine).shape == (fine.size, 3)
    coarse = np.arange(2001.0)
    coarse[-1] += 2.9995e-9
    assert forced_response(model, coarse).shape == (coarse.size, 3)
    coarse[-1] += 1e-11
    with pytest.raises(InvalidValueError, match="uniformly spaced"):
        forced_response(model, coarse)


def test_defective_model_with_varying_input_matches_python_control() -> None:
    # The exact fallback (augmented matrix exponential) against python-control's forced_response, which
    # also holds the input linearly between samples.
    import control

    a = np.array([[-1.0, 1.0], [0.0, -1.0]])
    m = StateSpaceModel(a, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    t = time_grid(4.0, 0.02)
    u = np.sin(3 * t)
    ref = control.forced_response(control.ss(a, m.b, m.c, 0), t, u).outputs
    np.testing.assert_allclose(forced_response(m, t, u[:, None])[:, 0], ref, atol=1e-12)
