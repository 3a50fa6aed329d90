"""What the evaluation runs (SPEC §8): the evaluated entries and the one episode loop.

An :class:`Entry` is a classical controller (run through the env with
:class:`sc_gym.wrappers.ResidualWrapper` and a zero residual, so it sees exactly the env's plant,
limit, reward and divergence rule) or a trained agent (run through ``agents.load_agent(path)``'s
``make_env`` and ``predict``).  :func:`rollout` runs one episode of either and records what the
metrics and plots need.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, List, Optional, Tuple

import numpy as np

#: the first evaluation seed: evaluation uses seeds from 1,000,000 up (training and validation below)
EVAL_SEED0 = 1_000_000
#: the suite's impact models and tasks, in report order
IMPACTS = ("none", "gmb", "cfm", "cfm_emc")
TASKS = ("position", "speed")

CONTROLLER = "controller"
AGENT = "agent"


def zero_residual(obs) -> np.ndarray:
    """The policy of a classical controller: a zero residual action."""
    return np.zeros(1, dtype=np.float32)


@dataclass(frozen=True)
class Entry:
    """One evaluated entry: a classical controller or a trained agent.

    Attributes
    ----------
    kind : str
        ``"controller"`` or ``"agent"``.
    name : str
        The ``baselines.make`` name, or the agent's folder name.
    path : str or None
        The agent's folder (a run folder or a shipped agent's); None for a controller.
    """

    kind: str
    name: str
    path: Optional[str] = None

    @classmethod
    def controller(cls, name: str) -> "Entry":
        """A classical controller by its ``baselines.make`` name."""
        return cls(CONTROLLER, name)

    @classmethod
    def agent(cls, path) -> "Entry":
        """A trained agent by its folder; its name is the folder's (as ``Agent.name``)."""
        return cls(AGENT, Path(path).resolve().name, str(path))

    @property
    def is_agent(self) -> bool:
        return self.kind == AGENT

    @property
    def label(self) -> str:
        """The ``controller`` column of metrics.csv: the controller's name or ``agent:<name>``."""
        return f"agent:{self.name}" if self.is_agent else self.name

    def open(self, task: str, impact: str, randomized: bool) -> Tuple[object, Callable]:
        """The entry's env on the ``lab`` scenario and its policy ``policy(obs) -> action``.

        A controller runs on ``SliderCrankImpact-v0`` of ``task`` behind a zero-residual
        :class:`~sc_gym.wrappers.ResidualWrapper`; an agent on the env it was trained with (its
        own task).
        """
        if self.is_agent:
            from .agent import load_agent

            agent = load_agent(self.path)
            return agent.make_env(impact=impact, randomize=randomized, scenario="lab"), agent.predict
        import gymnasium as gym

        import sc_gym
        from sc_gym.wrappers import ResidualWrapper

        env = gym.make(sc_gym.ENV_ID, task=task, impact=impact, scenario="lab", randomize=randomized)
        return ResidualWrapper(env, base=self.name), zero_residual


@dataclass
class Episode:
    """What one episode recorded, one value per env step.

    Attributes
    ----------
    ret : float
        The return (sum of the rewards).
    tau : ndarray
        tau at the reset, then after every step (one longer than the per-step arrays).
    tracking_error, G_norm, current, axial_load_ratio : ndarray
        ``info`` of every step (``axial_load_ratio`` NaN where the env does not compute it).
    impacts : list
        The impact events of the episode, in order.
    terminated : bool
        The episode ended by termination (divergence), not truncation.
    success : bool
        ``info["success"]`` at the last step.
    rod_length : float
        The rig's rod length l, m.
    """

    ret: float
    tau: np.ndarray
    tracking_error: np.ndarray
    G_norm: np.ndarray
    current: np.ndarray
    axial_load_ratio: np.ndarray
    impacts: List
    terminated: bool
    success: bool
    rod_length: float

    @property
    def dt(self) -> np.ndarray:
        """Length of every step, tau."""
        return np.diff(self.tau)

    @property
    def steps(self) -> int:
        return len(self.G_norm)


def rollout(env, policy, seed: int) -> Episode:
    """Run one episode of ``policy(obs) -> action`` on ``env`` from ``env.reset(seed=seed)``."""
    obs, info = env.reset(seed=seed)
    tau, e, G, u, axial, events = [info["tau"]], [], [], [], [], []
    ret = 0.0
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        ret += r
        tau.append(info["tau"])
        e.append(info["tracking_error"])
        G.append(info["G_norm"])
        u.append(info["current"])
        axial.append(info["validity"].get("axial_load_ratio", float("nan")))
        events.extend(info["impacts"])
        if term or trunc:
            break
    return Episode(ret=ret, tau=np.asarray(tau), tracking_error=np.asarray(e), G_norm=np.asarray(G),
                   current=np.asarray(u), axial_load_ratio=np.asarray(axial, float), impacts=events,
                   terminated=bool(term), success=bool(info.get("success", False)),
                   rod_length=env.unwrapped.rig.rod_length)
