"""Seeded synthetic aeroelastic model sets with known modal structure (shared by the tests)."""

from __future__ import annotations

import numpy as np

from lpv_model_server import ModelSet, StateSpaceModel


def make_smooth_set(*, p: int = 12, m: int = 6, nu: int = 2, nw: int = 1, ny: int = 5, seed: int = 0,
                    crossing: bool = True, unstable_mode: bool = False, rigid: bool = True,
                    real_modes: int = 0) -> tuple[ModelSet, np.ndarray]:
    """A smooth set of models over Mach 0.5 ... 0.88 with known modes.

    Mode ``j`` has natural frequency ``w_j(M)`` linear in Mach and damping
    ratio ``z_j(M)``; with ``crossing`` modes 1 and 2 cross in frequency at
    mid-envelope.  The physical realisation is ``A = T diag(blocks) T^-1`` with
    one fixed random ``T`` (plus a weakly coupled 2-state rigid part), so the
    modal matrices vary smoothly.  Returns the set and the true eigenvalues
    ``(p, m)`` (``Im >= 0``) in the mode identity order.
    """
    rng = np.random.default_rng(seed)
    mach = np.linspace(0.5, 0.88, p)
    base = np.sort(rng.uniform(8.0, 70.0, m))
    slope = rng.uniform(-4.0, 4.0, m)
    if crossing and m >= 3:
        base[1], base[2] = 20.0, 26.0
        slope[1], slope[2] = 30.0, -5.0  # cross at M ~ 0.69
    zeta0 = rng.uniform(0.02, 0.1, m)
    n_r = 2 if rigid else 0
    n = n_r + 2 * m + real_modes
    tmat = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    b0 = rng.standard_normal((n, nu))
    e0 = rng.standard_normal((n, nw))
    c0 = rng.standard_normal((ny, n))
    b1, e1, c1 = (0.3 * rng.standard_normal(x.shape) for x in (b0, e0, c0))
    real_poles = -rng.uniform(5.0, 40.0, real_modes)
    models, eigs = [], []
    for i, mach_i in enumerate(mach):
        s = (mach_i - 0.5) / 0.38
        w = base + slope * s
        z = zeta0.copy()
        if unstable_mode:
            z[0] = 0.05 - 0.12 * s  # goes unstable at s ~ 0.42
        lam = -z * w + 1j * w * np.sqrt(1 - z**2)
        am = np.zeros((n, n))
        if rigid:
            am[:2, :2] = [[-1.2 - 0.5 * s, 1.0], [-4.0 - 2.0 * s, -1.8]]
            am[:2, n_r:n_r + 2] = 0.05
        for j in range(m):
            o = n_r + 2 * j
            am[o:o + 2, o:o + 2] = [[lam[j].real, lam[j].imag], [-lam[j].imag, lam[j].real]]
        for r in range(real_modes):
            o = n_r + 2 * m + r
            am[o, o] = real_poles[r] * (1 + 0.2 * s)
        a = tmat @ am @ np.linalg.inv(tmat)
        models.append(StateSpaceModel(a, b0 + s * b1, c0 + s * c1, None, e0 + s * e1,
                                      where=f"point {i}: "))
        eigs.append(lam)
    return ModelSet(mach, tuple(models), (0, 1) if rigid else ()), np.array(eigs)
