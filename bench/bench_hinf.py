"""Benchmark: sigma-shifted Hinf norm of 40- and 200-state systems, library vs slycot's ab13dd.

Baseline (named): ``control.linfnorm`` (python-control calling SLICOT's AB13DD through slycot) on
the shifted system ``(A - sigma I, B, C, D)``, tol 1e-10 (the library's default tol).  Seeded random
stable systems with 3 inputs and 22 outputs (the shape of the default aircraft model),
sigma = 0.2 rad/s.

Timing: the two sides alternate call by call in the same loop, and the best (minimum) time of
each over the repetitions is compared, so that load from other processes affects both alike.
Prints per system the best times, the ratio ab13dd time / library time (>= 1: the library is
not slower) and the relative difference of the values (goal <= 1e-6), then PASS/FAIL per goal.

The library runs its compiled kernels (numba; below 96 states the whole usual course up to the
certificate is compiled) when numba is installed, as in the project's venv; the first line says
which path ran.  ``LPV_MODEL_SERVER_JIT=0`` measures the NumPy path instead.  The first run on a
machine compiles the kernels (about 25 s, then cached on disk), before the timed calls.

Run: .venv/bin/python bench/bench_hinf.py [reps_n40 reps_n200]   (defaults 60 and 9)
"""

from __future__ import annotations

import sys
import time
import warnings
from collections.abc import Callable

import control
import numpy as np

from lpv_model_server import norms, sigma_hinf_norm

#: Goals of issue 2.
REL_GOAL = 1e-6
RATIO_GOAL = 1.0


def system(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n)) / np.sqrt(n)
    a -= (np.max(np.linalg.eigvals(a).real) + 0.05) * np.eye(n)
    return a, rng.standard_normal((n, 3)), rng.standard_normal((22, n)), 0.01 * rng.standard_normal((22, 3))


def interleaved_best(fns: list[Callable[[], float]], reps: int) -> tuple[list[float], list[float]]:
    """Best time and last value of each function, calling them in turn ``reps`` times."""
    best = [np.inf] * len(fns)
    vals = [0.0] * len(fns)
    for _ in range(reps):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            vals[i] = fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best, vals


def main() -> None:
    reps40 = int(sys.argv[1]) if len(sys.argv) > 1 else 60
    reps200 = int(sys.argv[2]) if len(sys.argv) > 2 else 9
    sigma = 0.2
    warnings.simplefilter("ignore")
    kernels = norms._kernels()
    if kernels is None:
        print("library path: NumPy (numba not installed or LPV_MODEL_SERVER_JIT=0)")
    else:
        import numba

        print(f"library path: compiled kernels (numba {numba.__version__})")
    print(f"best of {reps40} (n=40) / {reps200} (n=200) interleaved calls each")
    print(f"{'n':>5} {'seed':>4} {'ab13dd [ms]':>12} {'library [ms]':>13} {'ratio ab13dd/lib':>17} {'rel. diff':>10}")
    worst_rel, worst_ratio = 0.0, np.inf
    for n, reps in ((40, reps40), (200, reps200)):
        for seed in (1, 2, 3):
            a, b, c, d = system(n, seed)
            sys_ = control.ss(a - sigma * np.eye(n), b, c, d)

            def ref_fn(sys_: control.StateSpace = sys_) -> float:
                return float(control.linfnorm(sys_, tol=1e-10)[0])

            def lib_fn(a: np.ndarray = a, b: np.ndarray = b, c: np.ndarray = c, d: np.ndarray = d) -> float:
                return sigma_hinf_norm(a, b, c, d, sigma=sigma)

            ref_fn()
            lib_fn()  # warm-up
            (t_ref, t_lib), (ref, val) = interleaved_best([ref_fn, lib_fn], reps)
            rel = abs(val - ref) / ref
            ratio = t_ref / t_lib
            worst_rel, worst_ratio = max(worst_rel, rel), min(worst_ratio, ratio)
            print(f"{n:5d} {seed:4d} {t_ref * 1e3:12.3f} {t_lib * 1e3:13.3f} {ratio:17.2f} {rel:10.1e}")
    print(f"{'PASS' if worst_rel <= REL_GOAL else 'FAIL'}: max relative difference {worst_rel:.1e} "
          f"(goal <= {REL_GOAL:g})")
    print(f"{'PASS' if worst_ratio >= RATIO_GOAL else 'FAIL'}: smallest ratio ab13dd/library {worst_ratio:.2f} "
          f"(goal >= {RATIO_GOAL:g}, i.e. not slower)")


if __name__ == "__main__":
    main()
