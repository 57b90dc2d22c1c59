"""Benchmark: sigma-shifted Hinf norm of 40- and 200-state systems, library vs slycot's ab13dd.

Baseline (named): ``control.linfnorm`` (python-control calling SLICOT's AB13DD through slycot) on
the shifted system ``(A - sigma I, B, C, D)``.  Seeded random stable systems with 3 inputs and 22
outputs (the shape of the default aircraft model), sigma = 0.2 rad/s.  Prints the median time of
each over repeated runs, the ratio, and the relative difference of the values (goal <= 1e-6).

Run: .venv/bin/python bench/bench_hinf.py
"""

from __future__ import annotations

import time
import warnings

import control
import numpy as np

from lpv_model_server import sigma_hinf_norm


def system(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n)) / np.sqrt(n)
    a -= (np.max(np.linalg.eigvals(a).real) + 0.05) * np.eye(n)
    return a, rng.standard_normal((n, 3)), rng.standard_normal((22, n)), 0.01 * rng.standard_normal((22, 3))


def median_time(fn, reps: int) -> tuple[float, float]:
    times, val = [], 0.0
    for _ in range(reps):
        t0 = time.perf_counter()
        val = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(val)


def main() -> None:
    sigma = 0.2
    warnings.simplefilter("ignore")
    print(f"{'n':>5} {'ab13dd [ms]':>12} {'library [ms]':>13} {'ratio ab13dd/lib':>17} {'rel. diff':>10}")
    for n, reps in ((40, 40), (200, 7)):
        for seed in (1, 2, 3):
            a, b, c, d = system(n, seed)
            sys = control.ss(a - sigma * np.eye(n), b, c, d)
            t_ref, ref = median_time(lambda sys=sys: control.linfnorm(sys, tol=1e-10)[0], reps)
            t_lib, val = median_time(lambda a=a, b=b, c=c, d=d: sigma_hinf_norm(a, b, c, d, sigma=sigma), reps)
            print(f"{n:5d} {t_ref * 1e3:12.2f} {t_lib * 1e3:13.2f} {t_ref / t_lib:17.2f} {abs(val - ref) / ref:10.1e}")


if __name__ == "__main__":
    main()
