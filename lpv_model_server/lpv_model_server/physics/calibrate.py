"""Offline calibration of the ``gtm-like`` preset (run once; the result is written into the YAML).

The paper's GTM has its first torsion mode stable at Mach 0.77 and unstable at 0.78
(Al-Jiboory et al. 2017, Sec. 1 and Table 1).  With every other parameter fixed, the one
calibrated parameter is a common scale factor on the torsional stiffness GJ (root and tip):
the factor ``s`` solves ``Re lambda_torsion1(M = 0.775; s) = 0`` (Brent's method on a bracket
found by scanning), so that the flutter onset lies half-way between the two grid points.

Run ``python -m lpv_model_server.physics.calibrate [preset-or-file]``; it prints the factor
and the calibrated ``torsion_stiffness`` root/tip values to paste into the YAML.  On the
shipped preset the factor is 1 to within the tolerance (it is already calibrated).
"""

from __future__ import annotations

import sys

import numpy as np
import scipy.optimize

from ..errors import ConvergenceError
from .analysis import track_modes
from .config import WingConfig, load_wing

__all__ = ["ONSET_MACH", "calibrate_torsion_scale", "main", "torsion_damping_at"]

#: Target flutter-onset Mach number: half-way between the paper's grid points 0.77 and 0.78.
ONSET_MACH = 0.775


def _scaled(cfg: WingConfig, scale: float) -> WingConfig:
    return cfg.with_changes(torsion_stiffness=cfg.torsion_stiffness.scaled(scale))


def torsion_damping_at(cfg: WingConfig, mach: float = ONSET_MACH, label: str = "torsion 1") -> float:
    """Real part (1/s) of the eigenvalue of mode ``label`` of the generated model at ``mach``."""
    tr = track_modes(cfg, [mach])
    return float(tr.column(label)[0].real)


def calibrate_torsion_scale(cfg: WingConfig, *, mach: float = ONSET_MACH, low: float = 0.5, high: float = 2.0,
                            n_scan: int = 13, xtol: float = 1e-6) -> float:
    """GJ scale factor putting the first-torsion flutter onset at ``mach``.

    Parameters
    ----------
    cfg : WingConfig
        The wing to calibrate (its GJ distribution is the starting point).
    mach : float, optional
        Target onset Mach number.
    low, high : float, optional
        Range of scale factors scanned for the bracket (a stiffer wing flutters later).
    n_scan : int, optional
        Scan points (geometric spacing).
    xtol : float, optional
        Absolute tolerance of Brent's method on the factor.

    Returns
    -------
    float
        The factor ``s``; ``torsion_stiffness.scaled(s)`` is the calibrated distribution.

    Raises
    ------
    ConvergenceError
        If no sign change (unstable at the low end, stable at the high end) is found.
    """
    scales = np.geomspace(low, high, n_scan)
    vals = np.full(n_scan, np.nan)
    for k, s in enumerate(scales):
        try:
            vals[k] = torsion_damping_at(_scaled(cfg, float(s)), mach)
        except ConvergenceError:  # a mode turned real (divergence) on the way: not a usable point
            continue
    # the largest factor at which the mode is still unstable, followed by a stable one
    idx = [k for k in range(n_scan - 1) if vals[k] > 0 >= vals[k + 1]]
    if not idx:
        raise ConvergenceError(
            f"no GJ scale in [{low}, {high}] ({n_scan} scan points) brackets the torsion-1 onset at Mach {mach}: "
            f"Re(lambda) = {np.array2string(vals, precision=3)}")
    k = idx[-1]
    root = scipy.optimize.brentq(lambda s: torsion_damping_at(_scaled(cfg, s), mach), float(scales[k]),
                                 float(scales[k + 1]), xtol=xtol)
    return float(root)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: print the calibrated GJ factor and values for a preset or file."""
    args = sys.argv[1:] if argv is None else argv
    cfg = load_wing(args[0] if args else "gtm-like")
    s = calibrate_torsion_scale(cfg)
    gj = cfg.torsion_stiffness.scaled(s)
    print(f"{cfg.name}: GJ scale factor {s:.6f} -> torsion_stiffness root {gj.root:.6e}, tip {gj.tip:.6e} N m^2 "
          f"(law {gj.law}); onset of 'torsion 1' at Mach {ONSET_MACH}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
