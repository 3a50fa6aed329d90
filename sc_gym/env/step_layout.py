"""The slot layouts of the env core's arrays, each declared once by name: the config vector
(``CF_*``), the info table's columns (``IN_*``, ``INFO_NAMES``), the plant table's extra columns
(``PL_*``), the state row's layout vector (``LY_*``, ``sc_gym.env.core.StateLayout``), the work row's
parts (``WK_*``), and the bundle of arrays the compiled step works on (:class:`StepArrays`).
Used by the compiled step (``sc_gym.env.step``) and the core (``sc_gym.env.core``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from sc_gym.physics.terms import KernelModel

__all__ = ["StepArrays", "work_offsets", "work_width", "INFO_NAMES", "N_INFO", "N_CF", "N_PL", "LAW_EXTERNAL"]

#: law code of a base controller evaluated in Python (the slow path of a user's controller)
LAW_EXTERNAL = -1

# slots of the config vector ``cfg`` (the count follows the last slot)
(CF_LIMIT, CF_SCALE, CF_RESIDUAL, CF_HFREE, CF_MAXDTH, CF_MAXDDTH, CF_XIM, CF_SIDE, CF_TARGET,
 CF_POSITION, CF_TAU_END, CF_RA0, CF_RA1, CF_RA2, CF_RECORD, CF_VERSION) = range(16)
N_CF = CF_VERSION + 1
#: columns of the per-env info table, in order (``sc_gym.env.core.INFO_SCHEMA`` maps them to info keys)
INFO_NAMES = ("tau", "reference", "tracking_error", "G_norm", "current", "current_demand", "base_current",
              "residual_current", "contact", "axial_load_ratio", "terminated", "truncated", "success")
N_INFO = len(INFO_NAMES)
(IN_TAU, IN_REF, IN_E, IN_G, IN_U, IN_UCMD, IN_UBASE, IN_URES, IN_CONTACT, IN_RATIO, IN_TERM, IN_TRUNC,
 IN_SUCCESS) = range(N_INFO)
# columns of the plant table after prm, kmod, cmod
PL_RE, PL_CRATIO, PL_MB, PL_CODE = range(4)
N_PL = PL_CODE + 1
# slots of the layout vector (column offsets into a state row; ``sc_gym.env.core.StateLayout``)
LY_Y, LY_XR, LY_XO, LY_NO, LY_CS, LY_K, LY_TN, LY_TOK, LY_DONE, LY_UP, LY_W = range(11)
#: v1's integrated running costs: their number (``reward.running_cost``)
N_RUN = 3
# the parts of an env's work row, in order (:func:`work_offsets`): the sub-step's end state, a
# scratch state, the saved state row, the tracker's stage state, the base's state vector, its
# slopes, v1's running-cost integrals and their integrand now, a stage's (q, q'), the tracker's
# states at the sub-step's start; WK_END: the row's width
WK_Y1, WK_YTMP, WK_SAVE, WK_XS, WK_XCV, WK_DXC, WK_ACC, WK_CNOW, WK_QS, WK_XR0, WK_END = range(11)


def _work_offsets(ny, width, n_own, k):
    """Offsets of the parts ``WK_*`` of a work row (a tuple of 11, the last the width) for a
    plant state of ``ny``, a state row of ``width`` and ``n_own`` base states; k = n_modes + 1."""
    y1 = 0
    ytmp = y1 + ny
    save = ytmp + ny
    xs = save + width
    xcv = xs + 4 + n_own
    dxc = xcv + 4 + n_own
    acc = dxc + 4 + n_own
    cnow = acc + N_RUN
    qs = cnow + N_RUN
    xr0 = qs + 2 * k
    end = xr0 + 4
    return (y1, ytmp, save, xs, xcv, dxc, acc, cnow, qs, xr0, end)


work_offsets = njit(cache=True, inline="always", error_model="numpy")(_work_offsets)


def work_width(ny: int, width: int, n_own: int, k: int) -> int:
    """The width of an env's work row (``EnvCore.work``)."""
    return int(_work_offsets(ny, width, n_own, k)[WK_END])


class StepArrays(NamedTuple):
    """What the compiled step works on besides (lo, hi, mask, actions, base currents): the
    ``EnvCore``'s tables and constants, bound once per base controller (``EnvCore._bind``).

    The base law's gain table is not in it: the step takes it as its own argument (``None`` without
    a compiled law, so that numba prunes the law code at compile time, which it does for arguments
    only).  The step takes the rest as a plain tuple, ``tuple(StepArrays(...))``, and names them inside with
    ``StepArrays(*arrays)``: numba's dispatcher types a plain tuple in C, a NamedTuple in Python
    (measured: ~2 us more a call, a tenth of a single env's step).
    """

    S: np.ndarray  # (N, W) state rows (``StateLayout``)
    P: np.ndarray  # (N, npr + 2n + N_PL) plant rows: prm, kmod, cmod, then the PL_* columns
    lay: np.ndarray  # LY_* offsets into a state row
    npr: int  # length of prm
    n: int  # modes
    cfg: np.ndarray  # CF_* config
    a: np.ndarray  # the nominal model's modal integrals (``KernelModel.a``, ``.b``)
    b: np.ndarray
    grid: np.ndarray  # the control grid, tau
    rp: np.ndarray  # reward.reward_params
    tp: np.ndarray  # termination.termination_params
    sp: np.ndarray  # observation.observation_params
    law: int  # the base law's code (``baselines.compiled``), LAW_EXTERNAL or LAW_NONE
    n_shared: int  # the base law's states shared with the tracker
    cp: np.ndarray  # the base law's arrays
    vec: np.ndarray
    mkm: KernelModel  # the base law's design model and auxiliary model
    akm: KernelModel
    OBS: np.ndarray  # (N, n_obs) float32 observations
    REW: np.ndarray  # (N,) rewards
    TERMS: np.ndarray  # (N, reward.N_TERMS) reward terms
    INFO: np.ndarray  # (N, N_INFO) info figures
    EV: np.ndarray  # (N, rows, kern.N_EV) finished impacts
    TR: np.ndarray  # (N, rows, 2) contact samples
    REC: np.ndarray  # (1, rows, ny + 2) the recorded stages (record mode, N = 1)
    CNT: np.ndarray  # (N, kern.N_CT) int64 counters and status
    WK: np.ndarray  # (N, work_width) work rows (only their shape is used, see step_envs)
    STG: np.ndarray  # (N, 4, ny + 1) stage states
    KX: np.ndarray  # (N, 4, 4 + n_own) the tracker's and base's stage slopes
