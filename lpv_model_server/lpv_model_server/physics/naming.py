"""Physical names of the aeroelastic modes of a generated model ("bending 1", "torsion 1", "lag 3 of torsion 1").

Each mode of the model's modal form (:func:`~lpv_model_server.modal.modal_form`, rigid-body
partition excluded) is named from its eigenvector:

* the Perez-Arriaga participation factors ``|w_k[s] v_k[s]|`` (scale-free) split it between the
  structural states (``eta``, ``eta'``) and the aerodynamic lag states.  The lags are real modes
  (each lag state is a first-order state: it gives a real root, the structural modes are the
  oscillatory pairs): of the real modes, as many as there are lag states, those with the largest
  participation in the lag states, are the lags, whatever their share (near flutter a lag root
  can have more participation in the structure than in its own state, and is still that lag);
  further real modes (an overdamped structural mode) are structural;
* a structural mode is a torsion mode when more than half of its kinetic energy (the beam's mass
  matrix on the physical shape ``Phi eta``, bending and torsion degrees of freedom apart, as the
  in-vacuo labels of :mod:`.beam`) is in torsion, a bending mode otherwise; each kind is numbered
  by increasing natural frequency;
* a lag is named after its lag state (each lag state names one mode, by an assignment on the
  participation factors) and after the in-vacuo mode with the largest participation in it, the
  mode whose loads it carries: ``"lag 3 of torsion 1"`` (minimum-state),
  ``"lag 1 strip 12 of bending 1"`` (Jones).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import NDArray

from ..modal import modal_form
from ..model import StateSpaceModel
from .generator import WingAssembly

__all__ = ["mode_names", "point_mode_names"]


def _lag_label(state_name: str) -> str:
    """``lag3`` -> ``lag 3``; ``lag1_strip12`` -> ``lag 1 strip 12``."""
    parts = state_name.replace("_strip", " strip ").replace("lag", "lag ", 1).split()
    return " ".join(parts)


def mode_names(asm: WingAssembly, model: StateSpaceModel) -> tuple[str, ...]:
    """Names of the aeroelastic modes of ``model`` (a model of ``asm``), in modal-form order.

    Parameters
    ----------
    asm : WingAssembly
        The wing the model was generated from.
    model : StateSpaceModel
        One of its models (states ``[alpha, q, eta, eta', lags]``).

    Returns
    -------
    tuple of str
        One distinct name per aeroelastic mode of ``modal_form(model, rigid_states=(0, 1))``.
    """
    return point_mode_names(asm, [model])[0]


def point_mode_names(asm: WingAssembly, models: Sequence[StateSpaceModel]) -> tuple[tuple[str, ...], ...]:
    """:func:`mode_names` of every model (one row per model, each in its own modal-form order).

    The wing's energy matrices are formed once for all models.
    """
    beam = asm.beam
    is_t = np.zeros(beam.mass.shape[0], dtype=bool)
    is_t[2::3] = True
    # kinetic energy of the physical shape Phi eta, bending and torsion dofs apart: eta^H (Phi^T M Phi) eta
    mb = beam.modes.T @ np.where(~is_t[:, None] & ~is_t[None, :], beam.mass, 0.0) @ beam.modes
    mt = beam.modes.T @ np.where(is_t[:, None] & is_t[None, :], beam.mass, 0.0) @ beam.modes
    return tuple(_names(asm, model, mb, mt) for model in models)


def _names(asm: WingAssembly, model: StateSpaceModel, mb: NDArray[np.float64],
           mt: NDArray[np.float64]) -> tuple[str, ...]:
    m = asm.n_modes
    core = slice(2, 2 + 2 * m)
    mm = modal_form(model, rigid_states=(0, 1))
    lam, vl, vr = scipy.linalg.eig(model.a, left=True, right=True)
    wl = vl.conj().T
    part = np.abs(wl.T * vr)                              # (n, n): state s, eigenvalue k
    part /= part.sum(axis=0, keepdims=True)
    ks = [int(np.argmin(np.abs(lam - z))) for z in mm.eigenvalues]
    lag_share = [float(part[2 + 2 * m:, k].sum()) - float(part[core, k].sum()) for k in ks]
    real = sorted((j for j, size in enumerate(mm.block_sizes) if size == 1), key=lambda j: -lag_share[j])
    lags = set(real[:model.n_states - 2 - 2 * m])
    is_lag = [j in lags for j in range(len(ks))]
    beam = asm.beam
    names: list[str] = [""] * len(ks)
    count = {"bending": 0, "torsion": 0}
    for j, k in enumerate(ks):
        if is_lag[j]:
            continue
        eta = vr[2:2 + m, k]
        eb, et = float(np.real(eta.conj() @ mb @ eta)), float(np.real(eta.conj() @ mt @ eta))
        kind = "torsion" if et > eb else "bending"
        count[kind] += 1
        names[j] = f"{kind} {count[kind]}"
    lag_blocks = [j for j in range(len(ks)) if is_lag[j]]
    if lag_blocks:
        lag_part = part[2 + 2 * m:, [ks[j] for j in lag_blocks]]
        rows, cols = scipy.optimize.linear_sum_assignment(-lag_part.T)
        modal_part = part[2:2 + m] + part[2 + m:2 + 2 * m]
        for r, c in zip(rows, cols, strict=True):
            j = lag_blocks[r]
            owner = beam.labels[int(np.argmax(modal_part[:, ks[j]]))]
            names[j] = f"{_lag_label(model.state_names[2 + 2 * m + c])} of {owner}"
    return tuple(names)
