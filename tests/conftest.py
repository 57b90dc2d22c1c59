"""Shared fixtures: seeded synthetic aeroelastic model sets with known modal structure."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from lpv_model_server import ModelSet

sys.path.insert(0, str(Path(__file__).resolve().parent))

from synthetic import make_smooth_set

__all__ = ["make_smooth_set"]


@pytest.fixture
def smooth_set() -> Callable[..., tuple[ModelSet, np.ndarray]]:
    """Factory of smooth synthetic sets (see :func:`make_smooth_set`)."""
    return make_smooth_set
