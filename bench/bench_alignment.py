"""Benchmark: modal alignment of the default set, library vs a python-control loop.

Baseline (named): the straightforward user code -- for every neighbour pair and every mode pair
(j, k), build the sigma-shifted error system G_j - G_k with ``control.ss`` and call
``control.system_norm(err, 2)`` (18 points x 20 modes: 17 x 400 calls), then assign with
scipy's linear_sum_assignment.  Both start from the same modal forms; the H2 distances do not
depend on the basis of each mode, so the baseline's matrices must equal the library's (rows in
aligned order) to 1e-10 relative, and the permutations must agree.

Run: .venv/bin/python bench/bench_alignment.py   (prints times and the speed-up ratio)
"""

from __future__ import annotations

import time

import control
import numpy as np
import scipy.optimize

from lpv_model_server import align_modes, modal_form_set
from lpv_model_server.alignment import auto_sigma, permute_modes
from lpv_model_server.physics import generate_model_set, load_wing


def baseline(modal: tuple, sigma: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Sequential alignment with one control.system_norm call per mode pair."""
    mats, perms = [], []
    prev = modal[0]
    for cur in modal[1:]:
        m = cur.n_modes
        dist = np.empty((m, m))
        for j in range(m):
            sj = prev.block(j)
            gj = control.ss(prev.model.a[sj, sj] - sigma * np.eye(2), np.hstack([prev.model.b, prev.model.e])[sj],
                            prev.model.c[:, sj], 0)
            for k in range(m):
                sk = cur.block(k)
                gk = control.ss(cur.model.a[sk, sk] - sigma * np.eye(2), np.hstack([cur.model.b, cur.model.e])[sk],
                                cur.model.c[:, sk], 0)
                dist[j, k] = control.system_norm(gj - gk, 2)
        _, perm = scipy.optimize.linear_sum_assignment(dist)
        mats.append(dist)
        perms.append(perm)
        prev = permute_modes(cur, [int(k) for k in perm])
    return mats, perms


def main() -> None:
    ms = generate_model_set(load_wing("gtm-like"))
    modal = modal_form_set(ms)
    m = modal[0].n_modes
    print(f"set: {len(ms)} points x {m} modes x ({ms[0].n_inputs + ms[0].n_disturbances} inputs, "
          f"{ms[0].n_outputs} outputs)")
    sigma = auto_sigma(modal)
    t0 = time.perf_counter()
    ref_mats, ref_perms = baseline(modal, sigma)
    t_base = time.perf_counter() - t0
    reps = 5
    t0 = time.perf_counter()
    for _ in range(reps):
        res = align_modes(modal, metric="h2", sigma=sigma)
    t_lib = (time.perf_counter() - t0) / reps
    from lpv_model_server import modal_distances

    worst = 0.0
    for i in range(1, len(modal)):
        ours = modal_distances(res.models[i - 1], modal[i], metric="h2", sigma=sigma, inputs="all")
        worst = max(worst, float(np.max(np.abs(ours - ref_mats[i - 1]) / ref_mats[i - 1])))
    same = all(np.array_equal(res.permutations[i], ref_perms[i - 1]) for i in range(1, len(modal)))
    print(f"baseline (python-control system_norm loop, {len(modal) - 1} x {m * m} calls): {t_base:8.3f} s")
    print(f"library  (align_modes, h2, incl. basis matching):            {t_lib:8.4f} s")
    print(f"speed-up ratio baseline/library: {t_base / t_lib:8.1f}x   (goal >= 100x)")
    print(f"max relative difference of the distances: {worst:.2e} (goal <= 1e-10); permutations equal: {same}")


if __name__ == "__main__":
    main()
