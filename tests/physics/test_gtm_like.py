"""The default gtm-like preset against the calibration targets taken from Al-Jiboory et al. (2017):
first torsion mode stable at Mach 0.77 and unstable at 0.78 (Sec. 1), two unstable aeroelastic
modes at Mach 0.88 and lowest frequencies of order 10-70 rad/s there (Table 4), the 18 Mach
numbers of Table 1, 20 aeroelastic modes + short period, 5 sensor stations (Fig. 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lpv_model_server.physics import generate_model_set, load_wing, track_modes
from lpv_model_server.physics.aero import lift_slope

TABLE1 = [0.5, 0.52, 0.55, 0.57, 0.60, 0.62, 0.65, 0.67, 0.70, 0.72, 0.74, 0.75, 0.76, 0.77, 0.78, 0.80, 0.85, 0.88]


@pytest.fixture(scope="module")
def cfg():
    return load_wing("gtm-like")


@pytest.fixture(scope="module")
def tracked(cfg):
    return track_modes(cfg, cfg.mach)


def test_shapes_names_rigid_states(cfg) -> None:
    ms = generate_model_set(cfg)
    np.testing.assert_allclose(ms.parameter, TABLE1)
    m = ms[0]
    assert (m.n_states, m.n_inputs, m.n_disturbances, m.n_outputs) == (42, 2, 1, 22)
    assert ms.rigid_states == (0, 1)
    assert m.state_names[:2] == ("alpha", "q")
    assert m.input_names == ("elevator", "flap") and m.disturbance_names == ("gust",)
    assert m.output_names[4] == "bend_tip" and m.output_names[-2:] == ("alpha", "q")
    assert "torsion_rate_s3" in m.output_names and len(set(m.output_names)) == 22
    assert len(set(m.state_names)) == 42
    # outputs are states: D = 0; the gust and both controls reach the wing and the rigid body
    assert np.all(m.d == 0)
    assert np.all(np.abs(m.b[:2]).sum(axis=0) > 0) and np.abs(m.e[:2]).sum() > 0


def test_first_torsion_onset_between_077_and_078(tracked) -> None:
    t1 = tracked.column("torsion 1")
    i77, i78 = TABLE1.index(0.77), TABLE1.index(0.78)
    assert t1[i77].real < 0 < t1[i78].real
    # stable over the whole envelope below 0.78, unstable from 0.78 to 0.88
    assert np.all(t1[:i78].real < 0) and np.all(t1[i78:].real > 0)


def test_two_unstable_modes_at_088(tracked) -> None:
    lam = tracked.eigenvalues[-1]
    unstable = sorted(tracked.labels[j] for j in np.flatnonzero(lam.real > 0))
    assert unstable == ["torsion 1", "torsion 2"]
    assert tracked.short_period[-1].real < 0


def test_frequencies_at_088_of_order_of_table4(tracked) -> None:
    f = np.sort(tracked.frequency[-1])
    # Table 4: 10.5 ... 68.4 rad/s for the six retained modes; here the lowest five lie in 5-75 rad/s
    assert 5.0 < f[0] < 15.0
    assert np.all(f[:5] < 75.0)


def test_quasi_steady_gives_only_oscillatory_pairs(cfg) -> None:
    ms = generate_model_set(cfg)
    for model in ms.models:
        lam = np.linalg.eigvals(model.a)
        assert np.all(np.abs(lam.imag) > 1e-6)


def test_unsteady_adds_real_lag_eigenvalues(cfg) -> None:
    ucfg = cfg.with_changes(unsteady=True)
    ms = generate_model_set(ucfg, mach=(0.6,))
    lam = np.linalg.eigvals(ms[0].a)
    n_real = int(np.sum(np.abs(lam.imag) < 1e-9))
    assert ms[0].n_states == 42 + 2 * 60
    assert n_real >= 100  # most of the 120 lag states stay real, negative
    assert np.all(lam[np.abs(lam.imag) < 1e-9].real < 0)


def test_prandtl_glauert_trend(cfg) -> None:
    assert lift_slope(0.8) == pytest.approx(2 * math.pi / 0.6)
    assert lift_slope(0.8, prandtl_glauert=False) == pytest.approx(2 * math.pi)
    # without compressibility the wing is less loaded: torsion 1 stays stable at Mach 0.88
    tr = track_modes(cfg.with_changes(prandtl_glauert=False), [0.88])
    assert tr.column("torsion 1")[0].real < 0
    # with it, the aerodynamic damping of the first bending mode grows with Mach faster than V
    zeta = tracked_bending_damping(cfg)
    assert zeta[1] / zeta[0] > (0.88 / 0.5)


def tracked_bending_damping(cfg) -> np.ndarray:
    tr = track_modes(cfg, [0.5, 0.88])
    return tr.damping_ratio[:, tr.labels.index("bending 1")]
