"""Flutter of the wing: the p-k method with Theodorsen's function, and the onset in the generated models.

:func:`flutter_analysis` is the p-k solution below; :func:`state_space_flutter` finds the lowest
Mach number at which a generated state-space model (lag states and rigid aircraft included) has
an unstable eigenvalue other than the short period, the check that the time-domain
aerodynamics of :mod:`.unsteady` reproduce the frequency-domain flutter point.

For a speed ``V`` and a trial frequency ``omega`` the strip loads of :mod:`.aero` are made
real by splitting ``C(k) = F + i G`` (``k = omega b / V`` evaluated strip by strip) for
harmonic motion: the circulatory lift

``rho V b a0 C(k) (V theta + X_dot)``, ``X = -w + b (1/2 - a) theta``

becomes the stiffness ``rho V b a0 (F V theta - G omega X)`` plus the damping
``rho V b a0 (F X_dot + G V theta_dot / omega)``.  The modal quadratic eigenproblem
``(M_e p^2 + C_e p + K_e) eta = 0`` is solved and, for each mode, ``omega`` is replaced by
``Im p`` until it stops changing (Hassig 1971, "An approximate true damping solution of the
flutter equation by determinant iteration", J. Aircraft 8(11)).  Modes are followed from
speed to speed by eigenvector continuity; damping is reported as ``g = 2 Re p / Im p``.
The wing is clamped (the rigid aircraft is not part of this analysis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from ..distributed import IN_PROCESS, Executor
from ..errors import ConvergenceError, InvalidValueError
from ..io.modelset_files import FlutterPoint
from .aero import lift_slope, theodorsen
from .config import WingConfig
from .generator import WingAssembly, _matrices, assemble

__all__ = ["FlutterResult", "StateSpaceOnset", "flutter_analysis", "flutter_by_altitude", "state_space_flutter"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True, eq=False)
class FlutterResult:
    """Result of :func:`flutter_analysis`.

    Attributes
    ----------
    flutter_speed : float or None
        Lowest speed at which a mode's damping crosses zero, m/s (``None``: no flutter
        in the speed range).
    flutter_frequency : float or None
        Frequency of the flutter mode at that speed, rad/s.
    flutter_mach : float or None
        ``flutter_speed / speed_of_sound`` at the configured altitude.
    mode_index : int or None
        Index of the flutter mode among the in-vacuo modes (0-based, by frequency).
    mode_label : str or None
        Its in-vacuo label ("torsion 1", ...).
    density : float
        Air density used, kg/m^3.
    speed_of_sound : float
        m/s.
    speeds : ndarray, shape (n_v,)
        Speeds of the V-g / V-f data, m/s.
    frequency : ndarray, shape (n_v, n_modes)
        Modal frequencies, rad/s (V-f diagram).
    damping : ndarray, shape (n_v, n_modes)
        Damping ``g = 2 Re p / Im p`` (V-g diagram).
    mode_labels : tuple of str
        In-vacuo labels of the columns.
    """

    flutter_speed: float | None
    flutter_frequency: float | None
    flutter_mach: float | None
    mode_index: int | None
    mode_label: str | None
    density: float
    speed_of_sound: float
    speeds: FloatArray
    frequency: FloatArray
    damping: FloatArray
    mode_labels: tuple[str, ...]


class _PK:
    """Modal matrices of one wing for the p-k iteration."""

    def __init__(self, asm: WingAssembly, density: float) -> None:
        self.asm = asm
        self.rho = density
        b, a = asm.b, asm.a
        self.r34 = b * (0.5 - a)
        wgt = asm.strip_w
        self.pw = asm.nw.T * wgt[None, :]
        self.pt = asm.nt.T * wgt[None, :]
        pib2 = math.pi * density * b * b
        nw, nt = asm.nw, asm.nt
        # apparent-mass matrix (on eta'') and the speed-proportional part (on eta')
        lnd = pib2[:, None] * (-nw - (b * a)[:, None] * nt)
        mnd = pib2[:, None] * (-(b * a)[:, None] * nw - (b * b * (0.125 + a * a))[:, None] * nt)
        m = asm.n_modes
        self.m_eff = np.eye(m) - (self.pw @ lnd + self.pt @ mnd)
        self.c_nc_v = -(self.pw @ (pib2[:, None] * nt) + self.pt @ (-(pib2 * self.r34)[:, None] * nt))
        om = asm.beam.omega
        self.c_struct = np.diag(2.0 * asm.config.structural_damping * om)
        self.k_struct = np.diag(om**2)
        self.x = -nw + self.r34[:, None] * nt   # X per unit eta (and X_dot per unit eta')

    def eig(self, v: float, omega: float) -> tuple[ComplexArray, ComplexArray]:
        """Eigenvalues ``p`` (1/s) and modal eigenvectors at speed ``v`` and frequency ``omega``."""
        asm = self.asm
        mach = v / asm.speed_of_sound
        a0 = lift_slope(mach, asm.config.prandtl_glauert)
        w = max(omega, 1e-6)
        ck = theodorsen(w * asm.b / v)
        f, g = ck.real, ck.imag
        lc = self.rho * v * a0 * asm.b                    # per strip
        arm = (asm.a + 0.5) * asm.b
        # lift per unit eta (stiffness) and per unit eta' (damping)
        ls = lc[:, None] * (f[:, None] * v * asm.nt - (g * w)[:, None] * self.x)
        ld = lc[:, None] * (f[:, None] * self.x + (g * v / w)[:, None] * asm.nt)
        ka = self.pw @ ls + self.pt @ (arm[:, None] * ls)
        ca = self.pw @ ld + self.pt @ (arm[:, None] * ld)
        m = asm.n_modes
        k_e = self.k_struct - ka
        c_e = self.c_struct + v * self.c_nc_v - ca
        minv = np.linalg.inv(self.m_eff)
        big = np.zeros((2 * m, 2 * m))
        big[:m, m:] = np.eye(m)
        big[m:, :m] = -minv @ k_e
        big[m:, m:] = -minv @ c_e
        lam, vec = np.linalg.eig(big)
        return lam.astype(np.complex128), vec[:m].astype(np.complex128)


def _similarity(u: ComplexArray, vecs: ComplexArray) -> FloatArray:
    num = np.abs(np.conj(u) @ vecs)
    return np.asarray(num / (np.linalg.norm(u) * np.linalg.norm(vecs, axis=0) + 1e-300), dtype=np.float64)


def _pk_mode(pk: _PK, v: float, omega0: float, vec0: ComplexArray, tol: float, max_iter: int,
             label: str) -> tuple[complex, ComplexArray]:
    """Converge one mode at one speed; returns ``p`` and its eigenvector."""
    omega = omega0
    ref = vec0
    for it in range(1, max_iter + 1):
        lam, vec = pk.eig(v, omega)
        up = lam.imag > 1e-9
        if not np.any(up):
            raise ConvergenceError(f"p-k at V = {v:.4g} m/s, mode '{label}': no oscillatory root left")
        cand = np.flatnonzero(up)
        sim = _similarity(ref, vec[:, cand])
        closeness = np.abs(lam[cand].imag - omega) / max(omega, 1.0)
        k = cand[int(np.argmax(sim - 0.5 * closeness))]
        p = complex(lam[k])
        new = p.imag
        ref = vec[:, k]
        if abs(new - omega) <= tol * max(1.0, omega):
            return p, ref
        omega = new
        del it
    raise ConvergenceError(
        f"p-k iteration for mode '{label}' at V = {v:.6g} m/s did not converge in {max_iter} iterations "
        f"(tolerance {tol:g} relative on the frequency; last frequency {omega:.6g} rad/s)")


def flutter_analysis(cfg: WingConfig, *, speeds: ArrayLike | None = None, density: float | None = None,
                     n_modes: int | None = None, tol: float = 1e-7, max_iter: int = 200) -> FlutterResult:
    """p-k flutter analysis of the clamped wing of ``cfg``.

    Parameters
    ----------
    cfg : WingConfig
        The wing; its altitude gives density and speed of sound.
    speeds : array_like, optional
        Increasing speeds of the sweep, m/s (> 0).  Default: 60 speeds up to 1.5 times the
        largest configured Mach (capped at Mach 0.95 with Prandtl-Glauert).
    density : float, optional
        Air density override, kg/m^3 (e.g. 1.02 for the Goland wing's second reference).
    n_modes : int, optional
        Structural modes in the analysis (``cfg.n_modes`` by default).
    tol : float, optional
        Relative convergence tolerance of the frequency iteration.
    max_iter : int, optional
        Iteration budget per mode and speed.

    Returns
    -------
    FlutterResult

    Raises
    ------
    ConvergenceError
        If the frequency iteration does not converge (the message gives the iteration
        count and tolerance).
    InvalidValueError
        If the speeds are not positive and increasing.
    """
    asm = assemble(cfg, n_modes)
    rho = asm.density if density is None else float(density)
    if not rho > 0:
        raise InvalidValueError(f"density must be > 0, found {rho}")
    sos = asm.speed_of_sound
    if speeds is None:
        top = 1.5 * max(cfg.mach)
        if cfg.prandtl_glauert:
            top = min(top, 0.95)
        vs = np.linspace(top * sos / 60.0, top * sos, 60)
    else:
        vs = np.asarray(speeds, dtype=np.float64).reshape(-1)
    if vs.size < 2 or np.any(vs <= 0) or np.any(np.diff(vs) <= 0) or not np.all(np.isfinite(vs)):
        raise InvalidValueError("speeds must be at least two positive, finite, increasing values (m/s)")
    if cfg.prandtl_glauert and vs[-1] >= sos:
        raise InvalidValueError(f"speeds reach Mach {vs[-1] / sos:.3f}; Prandtl-Glauert strip theory needs Mach < 1")
    pk = _PK(asm, rho)
    m = asm.n_modes
    labels = asm.beam.labels
    omega = asm.beam.omega.copy()
    vecs = np.eye(m, dtype=np.complex128)
    freq = np.zeros((vs.size, m))
    damp = np.zeros((vs.size, m))
    states: list[tuple[FloatArray, ComplexArray]] = []
    for iv, v in enumerate(vs):
        for j in range(m):
            p, vec = _pk_mode(pk, float(v), float(omega[j]), vecs[:, j], tol, max_iter, labels[j])
            omega[j] = p.imag
            vecs[:, j] = vec
            freq[iv, j] = p.imag
            damp[iv, j] = 2.0 * p.real / p.imag
        states.append((omega.copy(), vecs.copy()))
    # first crossing of g from negative to non-negative
    flutter_v = flutter_w = None
    mode = None
    crossings = [(iv, j) for iv in range(1, vs.size) for j in range(m) if damp[iv - 1, j] < 0 <= damp[iv, j]]
    if crossings:
        iv0 = min(c[0] for c in crossings)
        cands = [j for (iv, j) in crossings if iv == iv0]
        best: tuple[float, float, int] | None = None
        for j in cands:
            om0, vec0 = states[iv0 - 1]

            def real_part(v: float, j: int = j, om0: FloatArray = om0, vec0: ComplexArray = vec0) -> float:
                p, _ = _pk_mode(pk, v, float(om0[j]), vec0[:, j], tol, max_iter, labels[j])
                return p.real

            vf = float(scipy.optimize.brentq(real_part, float(vs[iv0 - 1]), float(vs[iv0]), xtol=1e-6))
            p, _ = _pk_mode(pk, vf, float(om0[j]), vec0[:, j], tol, max_iter, labels[j])
            if best is None or vf < best[0]:
                best = (vf, p.imag, j)
        assert best is not None
        flutter_v, flutter_w, mode = best
    return FlutterResult(
        flutter_speed=flutter_v, flutter_frequency=flutter_w,
        flutter_mach=None if flutter_v is None else flutter_v / sos,
        mode_index=mode, mode_label=None if mode is None else labels[mode],
        density=rho, speed_of_sound=sos, speeds=vs, frequency=freq, damping=damp, mode_labels=labels,
    )


@dataclass(frozen=True, eq=False)
class StateSpaceOnset:
    """Result of :func:`state_space_flutter`.

    Attributes
    ----------
    mach : float or None
        Lowest Mach number with an unstable aeroelastic eigenvalue (``None``: none up to the top
        of the scan).
    speed : float or None
        The corresponding speed, m/s.
    frequency : float or None
        Natural frequency ``|lambda|`` of that eigenvalue at the onset, rad/s.
    density, speed_of_sound : float
        kg/m^3 and m/s.
    """

    mach: float | None
    speed: float | None
    frequency: float | None
    density: float
    speed_of_sound: float


def _least_stable(asm: WingAssembly, mach: float, density: float) -> tuple[float, float]:
    """Largest real part (1/s) and its ``|lambda|`` over the eigenvalues other than the short period."""
    a = _matrices(asm, mach, density)[0]
    lam, vl, vr = scipy.linalg.eig(a, left=True, right=True)
    part = np.abs(vl.conj()[0:2].T * vr[0:2].T).sum(axis=1) / np.maximum(
        np.abs(np.einsum("sk,sk->k", vl.conj(), vr)), 1e-300)
    # the short period: the eigenvalue (with its conjugate) most participating in alpha and q
    k_sp = int(np.argmax(np.where(lam.imag >= 0, part, -1.0)))
    keep = np.abs(lam - lam[k_sp]) > 0
    keep &= np.abs(lam - np.conj(lam[k_sp])) > 0
    k = int(np.argmax(np.where(keep, lam.real, -np.inf)))
    return float(lam[k].real), float(abs(lam[k]))


def state_space_flutter(cfg: WingConfig | WingAssembly, *, density: float | None = None, start: float = 0.05,
                        top: float | None = None, step: float = 0.01, xtol: float = 1e-6) -> StateSpaceOnset:
    """Flutter onset of the generated state-space models: the lowest Mach with an unstable aeroelastic mode.

    The eigenvalues of the full model (structure, lag states, rigid aircraft) are scanned from
    Mach ``start`` upwards in steps of ``step``; the first sign change of the largest real part
    (the short period excluded, identified by its participation in ``alpha`` and ``q``) is refined
    by Brent's method.

    Parameters
    ----------
    cfg : WingConfig or WingAssembly
        The wing (its ``aerodynamics`` decide the model).
    density : float, optional
        Air density override, kg/m^3 (the speed of sound stays that of the altitude).
    start : float, optional
        First Mach number of the scan.
    top : float, optional
        Last Mach number (default: as :func:`flutter_analysis`, 1.5 times the largest
        configured Mach, at most 0.95 with Prandtl-Glauert).
    step : float, optional
        Scan step in Mach.
    xtol : float, optional
        Absolute tolerance of the refined Mach number.

    Returns
    -------
    StateSpaceOnset
    """
    asm = cfg if isinstance(cfg, WingAssembly) else assemble(cfg)
    c = asm.config
    rho = asm.density if density is None else float(density)
    if not rho > 0:
        raise InvalidValueError(f"density must be > 0, found {rho}")
    hi = top if top is not None else (min(1.5 * max(c.mach), 0.95) if c.prandtl_glauert else 1.5 * max(c.mach))
    machs = np.arange(start, hi + 0.5 * step, step)
    sos = asm.speed_of_sound
    prev = None
    for mk in machs:
        re, _ = _least_stable(asm, float(mk), rho)
        if re >= 0.0:
            if prev is None:
                raise InvalidValueError(f"the model of {c.name} is already unstable at the first Mach number {mk:g}")
            mf = float(scipy.optimize.brentq(lambda x: _least_stable(asm, x, rho)[0], prev, float(mk), xtol=xtol))
            return StateSpaceOnset(mach=mf, speed=mf * sos, frequency=_least_stable(asm, mf, rho)[1], density=rho,
                                   speed_of_sound=sos)
        prev = float(mk)
    return StateSpaceOnset(mach=None, speed=None, frequency=None, density=rho, speed_of_sound=sos)


def _flutter_point(cfg: WingConfig) -> FlutterPoint:
    """The p-k and state-space flutter Mach numbers of ``cfg`` (one call of :func:`flutter_by_altitude`)."""
    try:  # the scan from the set's lowest Mach number, below which nothing is drawn
        onset = state_space_flutter(cfg, start=float(min(cfg.mach)))
    except InvalidValueError:  # already unstable there: the onset is below the set; scan from the default
        onset = state_space_flutter(cfg)
    return FlutterPoint(flutter_analysis(cfg).flutter_mach, onset.mach)


def flutter_by_altitude(cfg: WingConfig, *, executor: Executor = IN_PROCESS) -> dict[float, FlutterPoint]:
    """The flutter onset at every altitude of a wing's envelope, by the p-k solver and from the eigenvalues.

    Parameters
    ----------
    cfg : WingConfig
        The wing; its ``altitudes`` (or its one ``altitude``) are the altitudes, each analysed
        as the 1-D wing at that altitude, exactly as :func:`.generate_model_set` generates it.
    executor : Executor, keyword-only
        Where the analyses run, one call per altitude (in process by default).

    Returns
    -------
    dict of float to FlutterPoint
        Altitude (m) -> ``(pk_mach, state_space_mach)``: :func:`flutter_analysis`'s flutter Mach
        number and :func:`state_space_flutter`'s onset (``None``: none in the range).
    """
    alts = [float(h) for h in (cfg.altitudes or (cfg.altitude,))]
    cfgs = [cfg.with_changes(altitude=h, altitudes=()) for h in alts]
    return dict(zip(alts, executor.map(_flutter_point, {"cfg": cfgs}, stage="flutter per altitude"), strict=True))
