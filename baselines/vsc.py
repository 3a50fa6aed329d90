"""The paper's variable structure controller (eq. 22-27, 44-45) and its stabilizer (28-43).

Tau units throughout (gains as the paper prints them).  With the nominal model's
``theta'' = bq U - cn`` (``bq = A1 Qhat / omega_ref^2``, ``cn = A1 Nhat / omega_ref^2``, A1 the
first row of Mhat^-1, Nhat at qdot = omega_ref q') the law is::

    s = e' + 2 zeta omega_n e + omega_n^2 z_s,            z_s = int_0^tau e dtau
    W = 2 zeta omega_n e' + omega_n^2 e - r'' - cn
    U_VSC = -(W + k sat(s / eps)) / bq                    =>  s' = -k sat(s / eps) (nominal, no contact)

position: ``e = theta - theta_rm``, ``r'' = theta_rm''`` (reference model 47);
speed: ``e = int (theta' - omega_rm) dtau`` (44, a state), ``e' = theta' - omega_rm``,
``r'' = omega_rm'`` (reference model 46).

The stabilizer adds, for tau >= tau_t, ``U_s = -(L X) / bq`` with
``X = (theta - theta*, s, g - g*, g', z_s)`` and L from ``control.place`` on the linearized model
(38) (:mod:`baselines.stabilizer`); z_s runs on across the switch (no reset).

Controller states (integrated with the plant by ``sc_gym.simulation.simulate`` and the env):
position ``[theta_rm, theta_rm', theta_rm'', z_s]`` (``vsc_shaped``: the shaped command
``[c, c', c'']`` of :mod:`baselines.shaping` in the first three, + the start angle),
speed ``[omega_rm, omega_rm', e, z_s]``.

Anti-windup: z_s is integrated conditionally: while the applied current (``u_applied``) sits at
the limit the controller was made for and integrating e would push the demand further past it,
z_s is frozen.  The speed task's e is the tracking error itself (eq. 44) and always integrates.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.params import ConfigError

from baselines import vsc_kernels as F
from .antiwindup import limit_value
from .base import TrackingController, check_positive
from .compiled import LAW_VSC, VSC_OWN_SHARED, CompiledLaw, make_law
from .shaping import mean_delay, shaped_reference_start, shaper
from .stabilizer import (
    equilibrium,
    linearized_model,
    paper_poles,
    parse_poles,
    stabilizer_gain,
)

__all__ = ["VSC", "rigid_model"]


def rigid_model(model: SliderCrankModel) -> SliderCrankModel:
    """The n_modes = 0 model of the same rig (the rod as a rigid body), on the same time base."""
    return SliderCrankModel(model.rig.replace(n_modes=0), omega_ref=model.omega_ref)


class VSC(TrackingController):
    """VSC position or speed tracking, optionally with the stabilizer or a shaped command.

    Anti-windup: ``derivative`` freezes z_s while ``u_applied`` is at ``current_limit`` and
    integrating e would push the demand further past it (z_s lowers U as it grows).

    Parameters
    ----------
    name : str
        Registry name (``vsc``, ``vsc_stabilizer``, ...).
    model : SliderCrankModel
        The nominal model the law is designed on (A1, Nhat); for a rigid design the n_modes = 0
        model of the rig.
    task : {"position", "speed"}
    target : float
        theta* (rad) or theta'* (rad/tau).
    reference : dict
        ``kappa``, ``form``, ``zeta_r``, ``omega_nr``, ``lambda_r`` of the reference model.
    zeta, omega_n, k, eps : VSC gains (tau units).
    current_limit : float or None
        The limit designed for (anti-windup), A.
    stabilizer : dict, optional
        ``tau_switch`` (tau_t), ``poles`` ("paper" or a list of 2n+3 poles), ``mode_pole_real``;
        None: no stabilizer.
    shaping : dict, optional
        ``kind`` ("zv" | "zvd"), ``modes``, ``zeta``, ``lead`` ("mean" or a time in tau) (and
        optionally ``frequencies``, rad/tau): the command is the task's reference convolved with the
        shaper and led by ``lead`` (:mod:`baselines.shaping`); None: no shaping.
    """

    def __init__(self, name: str, model: SliderCrankModel, task: str, target: float, *, reference: dict,
                 zeta: float, omega_n: float, k: float, eps: float, current_limit: Optional[float],
                 stabilizer: Optional[dict] = None, shaping: Optional[dict] = None, description: str = ""):
        check_positive(f"controller '{name}' gain", zeta=zeta, omega_n=omega_n, k=k, eps=eps)
        super().__init__(name, model, task, target, reference, current_limit, description)
        self.gains = dict(zeta=zeta, omega_n=omega_n, k=k, eps=eps)
        self._args = model.kernel_args
        self._nq = model.n_q
        self._cp = self._law_vector()
        n = model.n_modes
        self.L, self.g_star = np.zeros(2 * n + 3), np.zeros(n)
        self.M_bar = self.Q_bar = self.poles = self.tau_switch = None
        if stabilizer is not None:
            self._design_stabilizer(**stabilizer)
        self.shaper = (np.array([1.0]), np.array([0.0]))
        self.shaper_lead = 0.0
        if shaping is not None:
            self._design_shaper(**shaping)
        self._shA = np.ascontiguousarray(self.shaper[0], dtype=float)
        # impulse times relative to the task's reference: t_i - lead (negative: ahead of it)
        self._sht = np.ascontiguousarray(self.shaper[1] - self.shaper_lead, dtype=float)
        self.n_states = 5 if self._cp[F.CP_SHAPED] else 4
        if task == "position":
            self.state_names = (["theta_cmd", "dtheta_cmd", "ddtheta_cmd", "z_s", "theta_start"] if self.n_states == 5
                                else ["theta_rm", "dtheta_rm", "ddtheta_rm", "z_s"])
        else:
            self.state_names = ["omega_rm", "domega_rm", "e", "z_s"]

    # design ----------------------------------------------------------------------------
    def _law_vector(self) -> np.ndarray:
        """The ``vsc_kernels.CP_*`` parameter vector of the law (no stabilizer, no shaping yet)."""
        cp = np.zeros(F.N_CP)
        cp[F.CP_TASK] = 0.0 if self.task == "position" else 1.0
        cp[F.CP_ZETA], cp[F.CP_OMEGA_N], cp[F.CP_K], cp[F.CP_EPS] = (self.gains[g] for g in ("zeta", "omega_n", "k", "eps"))
        cp[F.CP_TARGET] = self.target
        cp[F.CP_TAU_SWITCH] = math.inf
        cp[F.CP_OMEGA_REF] = self.model.omega_ref
        cp[F.CP_NQ] = self.model.n_q
        cp[F.CP_LIMIT] = limit_value(self.current_limit)
        a = self.reference.a
        cp[F.CP_A0], cp[F.CP_A1] = a[0], a[1]
        cp[F.CP_A2] = a[2] if a.shape[0] > 2 else 0.0
        cp[F.CP_THETA_EQ] = self.target
        return cp

    def _design_stabilizer(self, tau_switch: float, poles, mode_pole_real: float) -> None:
        """The pole-placement stabilizer (28)-(43) from ``tau_switch`` (tau) on, at theta*."""
        name, model = self.name, self.model
        if self.task != "position":
            raise ConfigError(f"controller '{name}': the stabilizer is designed for the position task")
        if not (math.isfinite(tau_switch) and tau_switch >= 0):
            raise ConfigError(f"controller '{name}' tau_switch = {tau_switch!r}: must be a finite time >= 0 (tau)")
        g = self.gains
        Mb, Qb = linearized_model(model, self.target, g["zeta"], g["omega_n"], g["k"], g["eps"])
        if isinstance(poles, str):
            if poles != "paper":
                raise ConfigError(f"controller '{name}' poles = {poles!r}: must be 'paper' or a list of "
                                  f"{2 * model.n_modes + 3} poles")
            P = paper_poles(model, self.target, g["zeta"], g["omega_n"], g["k"], g["eps"], mode_pole_real)
        else:
            P = parse_poles(poles)
        self.L = stabilizer_gain(Mb, Qb, P)
        self.M_bar, self.Q_bar, self.poles = Mb, Qb, P
        self.g_star = equilibrium(model, self.target)[1:].copy()
        self.tau_switch = float(tau_switch)
        self._cp[F.CP_TAU_SWITCH] = self.tau_switch

    def _design_shaper(self, kind: str, modes: int, zeta: float, lead="mean", frequencies=None) -> None:
        """A ZV/ZVD shaper of the task's reference for the first ``modes`` pinned-pinned modes (or
        the given ``frequencies``, rad/tau), led by ``lead``: "mean" (the shaper's mean delay
        ``sum A_i t_i``, the centred shaper) or a time in [0, the shaper's duration] (tau; 0: the
        causal shaper, which lags the reference by its mean delay)."""
        if self.task != "position":
            raise ConfigError(f"controller '{self.name}': input shaping is implemented for the position task")
        if frequencies is None:
            i = np.arange(1, int(modes) + 1, dtype=float)
            frequencies = i**2 * self.model.rig.omega_1 / self.model.omega_ref
        self.shaper = shaper(kind, list(np.asarray(frequencies, float)), zeta)
        duration = float(self.shaper[1][-1])
        if isinstance(lead, str):
            if lead != "mean":
                raise ConfigError(f"controller '{self.name}' gain shaper_lead = {lead!r}: must be 'mean' or a time in "
                                  f"[0, {duration:g}] tau (the shaper's duration)")
            lead = mean_delay(*self.shaper)
        elif isinstance(lead, (bool, np.bool_)) or not isinstance(lead, (int, float, np.integer, np.floating)) \
                or not 0.0 <= float(lead) <= duration:
            raise ConfigError(f"controller '{self.name}' gain shaper_lead = {lead!r}: must be 'mean' or a time in "
                              f"[0, {duration:g}] tau (the shaper's duration)")
        self.shaper_lead = float(lead)
        self._cp[F.CP_SHAPED] = 1.0

    # protocol ------------------------------------------------------------------------
    def initial_state(self, plant) -> np.ndarray:
        """Reference model at the plant's start (theta_rm(0) = theta(0) or omega_rm(0) = theta'(0);
        a shaped command: its state at tau = 0, :func:`baselines.shaping.shaped_reference_start`),
        zero error integrals."""
        if len(plant.q) < self._nq:
            raise ConfigError(f"controller '{self.name}' is designed on a model with {self._nq - 1} modes; the "
                              f"plant has only {len(plant.q) - 1}")
        x = np.zeros(self.n_states)
        if self.task == "position":
            x[0] = plant.q[0]
            if self.n_states == 5:  # the shaped command: the impulses ahead of tau = 0 have moved it
                x[:3] = shaped_reference_start(self._shA, self._sht, self.reference.a, float(plant.q[0]), self.target)
                x[4] = plant.q[0]
        else:
            x[0] = plant.dq[0]
        return x

    def derivative(self, tau, xc, plant, u_applied) -> np.ndarray:
        return F.vsc_derivative(float(tau), xc, plant.q, plant.dq, float(u_applied), self._cp, self._shA, self._sht)

    def current(self, tau, xc, plant) -> float:
        return F.vsc_current(float(tau), xc, plant.q, plant.dq, self._cp, self.L, self.g_star, self._args)

    def compiled(self) -> Optional[CompiledLaw]:
        """The compiled law (:mod:`baselines.compiled`): ``cp`` the ``vsc_kernels.CP_*`` vector,
        ``vec`` = L then g*; None for a shaped command (no compiled form)."""
        if self._cp[F.CP_SHAPED]:
            return None
        return make_law(LAW_VSC, self._cp, np.concatenate([self.L, self.g_star]), np.zeros((1, 1)), self._args,
                        self._args, self.n_states, VSC_OWN_SHARED, self.reference.a, self.target)

    # diagnostics -----------------------------------------------------------------------
    def signals(self, tau, xc, plant):
        """(e, e', reference acceleration, s) at one instant (tau units)."""
        return F.vsc_signals(float(tau), np.asarray(xc, float), np.asarray(plant.q, float),
                             np.asarray(plant.dq, float), self._cp)

    def sliding_history(self, traj) -> dict:
        """e, e' and s along a Trajectory of this controller (arrays)."""
        out = np.array([F.vsc_signals(float(t), xc, q, dq, self._cp)
                        for t, xc, q, dq in zip(traj.tau, traj.xc, traj.q, traj.dq)])
        return {"e": out[:, 0], "de": out[:, 1], "ref_acc": out[:, 2], "s": out[:, 3]}

    def __repr__(self) -> str:
        extra = f", tau_switch={self.tau_switch:g}" if self.tau_switch is not None else ""
        return f"<{self.name}: VSC {self.task}, target={self.target:g}{extra}>"
