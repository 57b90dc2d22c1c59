"""Shared fixtures for the io tests: seeded random model sets and grids."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lpv_model_server import LpvGrid, ModeDescriptor, ModelSet
from lpv_model_server.io import save_model_set
from lpv_model_server.io.npz_container import write_npz

MakeSet = Callable[..., ModelSet]


def random_model_set(rng: np.random.Generator, p: int = 5, n: int = 4, nu: int = 2, nw: int = 1, ny: int = 3,
                     rigid: tuple[int, ...] = (0, 1)) -> ModelSet:
    """A model set with distinct, non-trivial values in every entry."""
    return ModelSet.from_arrays(
        np.sort(rng.uniform(0.5, 0.9, p)) + np.arange(p) * 1e-3,
        rng.normal(size=(p, n, n)), rng.normal(size=(p, n, nu)), rng.normal(size=(p, ny, n)),
        rng.normal(size=(p, ny, nu)), rng.normal(size=(p, n, nw)) if nw else None,
        rigid_states=rigid,
        state_names=[f"state {k}" for k in range(n)], input_names=[f"inp_{k}" for k in range(nu)],
        disturbance_names=[f"gust{k}" for k in range(nw)], output_names=[f"tip é{k}" for k in range(ny)],
    )


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20170601)


@pytest.fixture
def make_set(rng: np.random.Generator) -> MakeSet:
    def make(**kw: object) -> ModelSet:
        return random_model_set(rng, **kw)  # type: ignore[arg-type]
    return make


@pytest.fixture
def npz_with(tmp_path: Path) -> Callable[..., Path]:
    """``npz_with(model_set, **extra)``: a model-set .npz (written by the library) with variables added or
    replaced, for the readers' checks of bad files."""
    def write(model_set: ModelSet, **extra: Any) -> Path:
        path = tmp_path / "base.npz"
        save_model_set(model_set, path)
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        arrays.update(extra)
        out = tmp_path / "bad.npz"
        with open(out, "wb") as fh:
            write_npz(fh, arrays)
        return out
    return write


@pytest.fixture
def grid(rng: np.random.Generator) -> LpvGrid:
    ms = random_model_set(rng, p=4, n=6, nu=2, nw=1, ny=3, rigid=(0, 1))
    modes = (ModeDescriptor("rigid", -1, 2, True), ModeDescriptor("mode 0", 0, 2), ModeDescriptor("mode 3", 3, 1),
             ModeDescriptor("mode 5", 5, 1))
    prov = {"source_hash": "ab" * 32, "norm": "h2", "delta": 0.05, "sigma": 1.5,
            "strategies": {"alignment": "assignment", "criterion": "agssd"}, "retained_points": [0, 3, 9, 17],
            "retained_modes": [0, 3, 5], "tool_version": "0.1.0"}
    return LpvGrid(ms, modes, prov)
