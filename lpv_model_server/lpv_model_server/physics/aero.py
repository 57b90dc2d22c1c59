"""Strip-theory aerodynamics: atmosphere, Theodorsen's function, R.T. Jones' approximation,
thin-airfoil flap effectiveness and the per-strip geometry.

Sign conventions (per unit span, on a section of semi-chord ``b``, elastic axis ``a b`` aft
of mid-chord): plunge ``w`` positive up, pitch ``theta`` positive nose up, lift ``L``
positive up, moment ``M`` about the EA positive nose up.  With the downwash at the
three-quarter-chord point

``Q = V theta - w_dot + b (1/2 - a) theta_dot``   (m/s)

Theodorsen's (1935) loads are (written for ``w = -h``)::

    L = pi rho b^2 (-w_ddot + V theta_dot - b a theta_ddot) + rho V b a0 C(k) Q
    M = pi rho b^2 (-b a w_ddot - V b (1/2 - a) theta_dot - b^2 (1/8 + a^2) theta_ddot)
        + b (a + 1/2) rho V b a0 C(k) Q

with ``a0 = 2 pi`` (incompressible) or ``2 pi / sqrt(1 - M^2)`` (Prandtl-Glauert); the
compressibility factor is applied to the circulatory part only.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.special
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "JONES_A",
    "JONES_B",
    "atmosphere",
    "flap_effectiveness",
    "lift_slope",
    "theodorsen",
]

FloatArray = NDArray[np.float64]

#: R.T. Jones' two-lag approximation of Wagner's function,
#: ``phi(s) = 1 - A1 exp(-b1 s) - A2 exp(-b2 s)`` with ``s = V t / b`` (Jones 1938, NACA
#: Report 681; the same numbers appear in Bisplinghoff, Ashley & Halfman, Aeroelasticity, 1955).
JONES_A = (0.165, 0.335)
JONES_B = (0.0455, 0.3)


def atmosphere(altitude: float) -> tuple[float, float]:
    """Density (kg/m^3) and speed of sound (m/s) of the ICAO standard atmosphere (``ambiance``).

    Parameters
    ----------
    altitude : float
        Geometric altitude, m.
    """
    from ambiance import Atmosphere

    atm = Atmosphere(altitude)
    return float(np.asarray(atm.density).reshape(-1)[0]), float(np.asarray(atm.speed_of_sound).reshape(-1)[0])


def lift_slope(mach: float, prandtl_glauert: bool = True) -> float:
    """Section lift-curve slope, 1/rad: ``2 pi`` or ``2 pi / sqrt(1 - M^2)``."""
    if not prandtl_glauert:
        return 2.0 * math.pi
    return 2.0 * math.pi / math.sqrt(1.0 - mach * mach)


def theodorsen(k: ArrayLike) -> NDArray[np.complex128]:
    """Theodorsen's function ``C(k) = H1(k) / (H1(k) + i H0(k))`` (Hankel functions of the 2nd kind).

    Parameters
    ----------
    k : array_like
        Reduced frequency ``omega b / V`` (> 0).
    """
    kk = np.asarray(k, dtype=np.float64)
    h1 = scipy.special.hankel2(1, kk)
    h0 = scipy.special.hankel2(0, kk)
    return np.asarray(h1 / (h1 + 1j * h0), dtype=np.complex128)


def flap_effectiveness(chord_fraction: float) -> tuple[float, float]:
    """Thin-airfoil flap derivatives for a plain trailing-edge flap.

    With the hinge at ``x/c = 1 - E`` and ``cos(theta_h) = 2 E - 1`` (Glauert 1927; Anderson,
    Fundamentals of Aerodynamics, sec. 4.10):

    * ``tau = dalpha_eff/ddelta = 1 - (theta_h - sin theta_h) / pi`` (lift, as an angle of attack),
    * ``dCm_c/4/ddelta = -sin(theta_h) (1 - cos(theta_h)) / 2`` (incompressible).

    Parameters
    ----------
    chord_fraction : float
        Flap chord over local chord ``E``, in (0, 1).

    Returns
    -------
    tau, cm_delta : float
        Effectiveness (dimensionless) and quarter-chord moment derivative (1/rad).
    """
    th = math.acos(2.0 * chord_fraction - 1.0)
    tau = 1.0 - (th - math.sin(th)) / math.pi
    cm = -0.5 * math.sin(th) * (1.0 - math.cos(th))
    return tau, cm
