"""What the evaluation runs (docs/agents.md): the evaluated entries and the one episode loop.

An :class:`EvalEntry` is a classical controller (run through the env with
:class:`sc_gym.env.wrappers.ResidualWrapper` and a zero residual, so it sees exactly the env's plant,
limit, reward and divergence rule) or a trained agent (run through ``agents.load_agent(path)``'s
``make_env`` and ``predict``).  :func:`rollout` runs one episode of either and records what the
metrics and plots need.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from sc_gym.env.episode import EpisodeRecord, EpisodeRecorder, record_episode, sub_env_info

#: the first evaluation seed: evaluation uses seeds from 1,000,000 up (training and validation below)
EVAL_SEED0 = 1_000_000
#: the suite's impact models and tasks, in report order
IMPACTS = ("none", "gmb", "cfm", "cfm_emc")
TASKS = ("position", "speed")

CONTROLLER = "controller"
AGENT = "agent"


def zero_residual(obs) -> np.ndarray:
    """The policy of a classical controller: a zero residual action (one per row of a batch)."""
    return np.zeros(np.shape(obs)[:-1] + (1,), dtype=np.float32)


@dataclass(frozen=True)
class EvalEntry:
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
    def controller(cls, name: str) -> "EvalEntry":
        """A classical controller by its ``baselines.make`` name."""
        return cls(CONTROLLER, name)

    @classmethod
    def agent(cls, path) -> "EvalEntry":
        """A trained agent by its folder; its name is the folder's (as ``Agent.name``)."""
        return cls(AGENT, Path(path).resolve().name, str(path))

    @property
    def is_agent(self) -> bool:
        return self.kind == AGENT

    @property
    def label(self) -> str:
        """The ``controller`` column of metrics.csv: the controller's name or ``agent:<name>``."""
        return f"agent:{self.name}" if self.is_agent else self.name

    def open(self, task: str, impact: str, randomized: bool, env_id: Optional[str] = None) -> Tuple[object, Callable]:
        """The entry's env on the ``lab`` scenario and its policy ``policy(obs) -> action``.

        A controller runs on ``env_id`` (default ``SliderCrankImpact-v1``) of ``task`` behind a
        zero-residual :class:`~sc_gym.env.wrappers.ResidualWrapper`; an agent on the env it was trained
        with (its own task and env id).
        """
        if self.is_agent:
            from agents.agent import load_agent

            agent = load_agent(self.path)
            return agent.make_env(impact=impact, randomize=randomized, scenario="lab"), agent.predict
        from agents.agent import make_env

        return make_env(self._controller_config(task, env_id), impact=impact, scenario="lab",
                        randomize=randomized), zero_residual

    def open_vector(self, task: str, impact: str, randomized: bool, num_envs: int,
                    env_id: Optional[str] = None) -> Optional[Tuple[object, Callable]]:
        """The entry's native vector env of ``num_envs`` sub-envs and its batched policy, as
        :meth:`open`; None when the entry has no vector face (a base controller without a compiled
        law, such as ``vsc_shaped``: it runs on the single env)."""
        from agents.agent import make_native_vec_env

        if self.is_agent:
            from agents.agent import load_agent

            agent = load_agent(self.path)
            cfg, policy = agent.config, agent.predict
        else:
            cfg, policy = self._controller_config(task, env_id), zero_residual
        venv = make_native_vec_env(cfg, num_envs, impact=impact, scenario="lab", randomize=randomized)
        return None if venv is None else (venv, policy)

    def _controller_config(self, task: str, env_id: Optional[str]) -> dict:
        """The agent-style config of a controller: a zero-residual wrapper over it as the base."""
        import sc_gym

        return {"env_id": env_id or sc_gym.ENV_ID_V1, "task": task, "env_kwargs": {"task": task},
                "wrapper": {"residual": True, "base": self.name}}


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

    The current before the first step is 0 A (the drive starts at rest; v1's ``u_prev`` at reset).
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


#: what an evaluation episode records of each step's info (``sc_gym.env.episode``): tau also at the reset
_FIELDS = {"tau": lambda info: float(info["tau"]), "e": lambda info: float(info["tracking_error"]),
           "G": lambda info: float(info["G_norm"]), "u": lambda info: float(info["current"]),
           "axial": lambda info: float(info["validity"].get("axial_load_ratio", float("nan")))}


def _recorder() -> EpisodeRecorder:
    return EpisodeRecorder(_FIELDS, at_reset=("tau",))


def _episode(rec: EpisodeRecord, rod_length: float) -> Episode:
    s = rec.series
    return Episode(ret=rec.ret, tau=np.asarray(s["tau"]), tracking_error=np.asarray(s["e"]), G_norm=np.asarray(s["G"]),
                   current=np.asarray(s["u"]), axial_load_ratio=np.asarray(s["axial"], float), impacts=rec.impacts,
                   terminated=rec.terminated, success=rec.success, rod_length=rod_length)


def rollout(env, policy, seed: int) -> Episode:
    """Run one episode of ``policy(obs) -> action`` on ``env`` from ``env.reset(seed=seed)``."""
    rec = record_episode(env, policy, _FIELDS, seed=seed, at_reset=("tau",))
    return _episode(rec, env.unwrapped.rig.rod_length)


def vector_rollout(venv, policy, seeds: Sequence[int]) -> List[Episode]:
    """Run one episode per seed at once on a native vector env of ``len(seeds)`` sub-envs (all of
    a cell's seeds in one compiled call per step); sub-env i is reset with ``seeds[i]`` and its
    :class:`Episode` equals :func:`rollout`'s on the single env of that seed.

    ``policy(obs_batch) -> action_batch``; a sub-env that has finished is stepped on (the vector
    env's next-step autoreset) but its record stops at its last step.
    """
    n = len(seeds)
    if venv.num_envs != n:
        raise ValueError(f"vector_rollout: {venv.num_envs} sub-envs for {n} seeds")
    obs, info = venv.reset(seed=[int(s) for s in seeds])
    recorders = [_recorder() for _ in range(n)]
    for i, recorder in enumerate(recorders):
        recorder.reset(sub_env_info(info, i))
    running = np.ones(n, dtype=bool)
    while running.any():
        obs, r, term, trunc, info = venv.step(policy(obs))
        for i in np.flatnonzero(running):
            recorder = recorders[i]
            recorder.step(float(r[i]), term[i], trunc[i], sub_env_info(info, i))
            running[i] = not recorder.record.done
    rod = venv.unwrapped.rig.rod_length
    return [_episode(recorder.record, rod) for recorder in recorders]
