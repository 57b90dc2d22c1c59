"""Benchmark: generate + build on Mach x altitude envelopes, the time of each stage and its growth with p.

Sets (the physics model of the gtm-like wing, n = 42 states):

* ``gtm-like-envelope``: Table 1's 18 Mach numbers x 5 altitudes (9-13 km), p = 90;
* a 40 x 25 set: 40 Mach numbers evenly in 0.5..0.88 x 25 altitudes evenly in 9..13 km, p = 1000;
* for the growth with p, the same family on 10 x 5 and 20 x 10 points.

Each is built as ``lpv-grid build --delta 5 --criterion interpolation --energy 0.9`` would
(``build_grid``), with the time of each stage (generation, modal form, alignment, grid
reduction, CMCA and the reduced grid, writing the grid file and JSON); the growth exponent of
each stage is the least-squares slope of log t against log p.

Named baseline, measured in the same run: what a user does without N-D grids -- one 1-D build
per altitude (``build_grid`` on each altitude's Mach line, same settings).  The ratio N-D /
per-altitude says what the N-D build costs on top (edges along altitude, the face check, the
tensor reduction with its certification of every dropped point).

Run: .venv/bin/python bench/bench_envelope.py [--quick]   (--quick: skip the 40 x 25 set)
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from lpv_model_server import ModelSet, agssd, align_modes, cmca, modal_form_set
from lpv_model_server.io import model_set_hash, save_grid
from lpv_model_server.physics import generate_model_set, load_wing
from lpv_model_server.pipeline import build_grid

#: delta 5 drops points of the 50-state default (at 0.5 it keeps them all).
SETTINGS: dict[str, Any] = {"norm": "h2", "delta": 5.0, "criterion": "interpolation", "energy": 0.9}


def _staged(ms: ModelSet, out: Path) -> dict[str, float]:
    """The calls ``build_grid`` makes, in its order and with its arguments, each timed, then the write."""
    times: dict[str, float] = {}
    t_all = time.perf_counter()

    def timed(stage: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        res = fn(*args, **kwargs)
        times[stage] = time.perf_counter() - t0
        return res

    modal = timed("modal form", modal_form_set, ms)
    aligned = timed("alignment", align_modes, modal, metric=SETTINGS["norm"], grid=ms.grid)
    red = timed("grid reduction", agssd, aligned, delta=SETTINGS["delta"], metric=SETTINGS["norm"],
                criterion=SETTINGS["criterion"])
    t0 = time.perf_counter()
    costs = cmca(aligned, energy=SETTINGS["energy"])
    grid = costs.grid(red.retained, axes=ms.grid.subgrid(red.retained_axes)[0])
    times["modal cost analysis"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    save_grid(grid, out / "grid.npz")
    times["write"] = time.perf_counter() - t1
    times["build"] = time.perf_counter() - t_all
    times["retained"] = float(len(red.retained))
    times["max_error"] = float(red.max_error)
    times["faces"] = float(len(aligned.inconsistent_faces))
    # the same result as the library's one call
    ref = build_grid(ms, source_hash=model_set_hash(ms), **SETTINGS)
    assert ref.reduction.retained == red.retained and ref.cmca.retained == costs.retained
    return times


def _case(name: str, mach: np.ndarray, altitudes: np.ndarray, out: Path) -> dict[str, float]:
    cfg = load_wing("gtm-like").with_changes(altitudes=tuple(float(h) for h in altitudes),
                                             altitude=float(altitudes[0]))
    t0 = time.perf_counter()
    ms = generate_model_set(cfg, mach=tuple(float(m) for m in mach))
    t_gen = time.perf_counter() - t0
    row = {"generate": t_gen, **_staged(ms, out), "p": float(len(ms))}
    # baseline: one 1-D build per altitude, on the same models
    t0 = time.perf_counter()
    for k in range(altitudes.size):
        line = ms.subgrid([list(range(mach.size)), [k]])
        one = type(ms)(mach, line.models, line.rigid_states, "mach")
        build_grid(one, source_hash=model_set_hash(one), **SETTINGS)
    row["per_altitude_1d"] = time.perf_counter() - t0
    print(f"{name:>22}  p = {len(ms):5d}  generate {t_gen:6.2f} s  modal form {row['modal form']:6.2f}  alignment "
          f"{row['alignment']:6.2f}  grid reduction {row['grid reduction']:6.2f}  CMCA+grid "
          f"{row['modal cost analysis']:6.2f}  write {row['write']:5.2f}  build {row['build']:6.2f} s   retained "
          f"{int(row['retained'])}, max error {row['max_error']:.3g}, {int(row['faces'])} inconsistent faces   "
          "per-altitude 1-D builds "
          f"{row['per_altitude_1d']:6.2f} s  ratio N-D / per-altitude {row['build'] / row['per_altitude_1d']:5.2f}")
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the 40 x 25 set")
    args = ap.parse_args()
    env = load_wing("gtm-like-envelope")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        rows.append(_case("gtm-like-envelope", np.asarray(env.mach), np.asarray(env.altitudes), out))
        sizes = [(10, 5), (20, 10)] + ([] if args.quick else [(40, 25)])
        for pm, pa in sizes:
            rows.append(_case(f"{pm} x {pa}", np.linspace(0.5, 0.88, pm), np.linspace(9000.0, 13000.0, pa), out))
    family = rows[1:]
    if len(family) >= 2:
        p = np.log([r["p"] for r in family])
        print("growth with p (slope of log t vs log p over the " + ", ".join(str(int(r["p"])) for r in family)
              + "-point sets):")
        for stage in ("generate", "modal form", "alignment", "grid reduction", "modal cost analysis", "write", "build"):
            slope = np.polyfit(p, np.log([max(r[stage], 1e-6) for r in family]), 1)[0]
            print(f"  {stage:>20}: t ~ p^{slope:.2f}")


if __name__ == "__main__":
    main()
