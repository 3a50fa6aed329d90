"""The one episode recorder: step an env through an episode and keep what its info says.

Every episode loop of the project runs through :func:`record_episode` (or, on a native vector
env, :class:`EpisodeRecorder` per sub-env with :func:`sub_env_info`): the evaluation's
``agents.evaluation.rollout.rollout`` and ``vector_rollout``, the oracle cells' replays
(``agents.oracle``), the sub-step study's replays (``bench/env_substep_accuracy.py``) and the GIF
of ``docs/make_episode_gif.py``.  What a loop records beyond the return, the summed reward terms,
the impacts and the end is its ``fields``: name -> ``f(info)`` evaluated after every step (and,
with ``at_reset``, once on the reset's info first).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Union

__all__ = ["EpisodeRecord", "EpisodeRecorder", "record_episode", "sub_env_info"]


@dataclass
class EpisodeRecord:
    """What :class:`EpisodeRecorder` kept of one episode.

    Attributes
    ----------
    ret : float
        The return (the rewards summed in step order).
    steps : int
        Steps taken.
    terminated, truncated : bool
        How the last step ended (both False when the actions ran out first).
    success : bool
        ``info["success"]`` of the last step (False where absent).
    impacts : list
        ``info["impacts"]`` of every step, in order.
    terms : dict
        ``info["reward_terms"]`` summed over the steps, per term.
    series : dict
        Per field: its values, the reset's first where the field is recorded at reset.
    info : dict
        The last step's info (the reset's before any step).
    """

    ret: float = 0.0
    steps: int = 0
    terminated: bool = False
    truncated: bool = False
    success: bool = False
    impacts: List = field(default_factory=list)
    terms: Dict[str, float] = field(default_factory=dict)
    series: Dict[str, list] = field(default_factory=dict)
    info: Mapping = field(default_factory=dict)

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated


class EpisodeRecorder:
    """Records one episode from its reset's and steps' info dicts.

    Parameters
    ----------
    fields : dict
        name -> ``f(info)``: a value recorded after every step.
    at_reset : iterable of str
        The fields also recorded on the reset's info (their series are one longer).
    terms : iterable of str, optional
        The reward terms to sum (``info["reward_terms"]``; each starts at 0); None: none.
    """

    def __init__(self, fields: Optional[Mapping[str, Callable]] = None, at_reset: Iterable[str] = (),
                 terms: Optional[Iterable[str]] = None):
        self.fields = dict(fields or {})
        self.at_reset = tuple(at_reset)
        self.record = EpisodeRecord(terms=dict.fromkeys(terms, 0.0) if terms is not None else {},
                                    series={name: [] for name in self.fields})
        self._sum_terms = terms is not None

    def reset(self, info: Mapping) -> None:
        """The reset's info: the ``at_reset`` fields' first values."""
        rec = self.record
        rec.info = info
        for name in self.at_reset:
            rec.series[name].append(self.fields[name](info))

    def step(self, reward, terminated, truncated, info: Mapping) -> None:
        """One step's outcome (``env.step``'s reward, terminated, truncated and info)."""
        rec = self.record
        rec.ret += reward
        rec.steps += 1
        rec.info = info
        if self._sum_terms:
            for k, v in info["reward_terms"].items():
                rec.terms[k] += v
        for name, f in self.fields.items():
            rec.series[name].append(f(info))
        rec.impacts.extend(info["impacts"])
        rec.terminated, rec.truncated = bool(terminated), bool(truncated)
        if rec.done:
            rec.success = bool(info.get("success", False))


def record_episode(env, actions: Union[Callable, Iterable], fields: Optional[Mapping[str, Callable]] = None, *,
                   seed: Optional[int] = None, reset: bool = True, at_reset: Iterable[str] = (),
                   terms: Optional[Iterable[str]] = None) -> EpisodeRecord:
    """Run ``env`` to the episode's end and record it (:class:`EpisodeRecorder`).

    Parameters
    ----------
    env : gymnasium.Env
        A single env.
    actions : callable or iterable
        A policy ``actions(obs) -> action``, or the actions to give in turn (the episode then also
        stops when they run out).
    fields, at_reset, terms
        What to record (:class:`EpisodeRecorder`).
    seed : int, optional
        ``env.reset(seed=seed)``'s seed.
    reset : bool
        Reset first (False: record from where the env is, after the caller's reset; ``at_reset``
        fields are then not recorded).
    """
    recorder = EpisodeRecorder(fields, at_reset if reset else (), terms)
    obs = None
    if reset:
        obs, info = env.reset(seed=seed)
        recorder.reset(info)
    policy = actions if callable(actions) else None
    it = None if policy is not None else iter(actions)
    rec = recorder.record
    while not rec.done:
        if policy is not None:
            a = policy(obs)
        else:
            a = next(it, None)
            if a is None:
                break
        obs, r, term, trunc, info = env.step(a)
        recorder.step(r, term, trunc, info)
    return rec


class _SubInfo(Mapping):
    """Sub-env i's view of a vector env's info (see :func:`sub_env_info`)."""

    __slots__ = ("_info", "_i")

    def __init__(self, info: Mapping, i: int):
        self._info, self._i = info, i

    def __getitem__(self, key):
        info, i = self._info, self._i
        if key == "impacts":
            return info[key][i] if info["_impacts"][i] else []
        if key.startswith("_") or not self._has(key):
            raise KeyError(key)
        v = info[key]
        return _SubInfo(v, i) if isinstance(v, Mapping) else v[i]

    def _has(self, key) -> bool:
        mask = self._info.get("_" + key)
        return key in self._info and (mask is None or bool(mask[self._i]))

    def __iter__(self):
        return (k for k in self._info if not k.startswith("_") and (k == "impacts" or self._has(k)))

    def __len__(self):
        return sum(1 for _ in self)


def sub_env_info(info: Mapping, i: int) -> Mapping:
    """Sub-env i's info of a native vector env's step as the single env's (a read-only view):
    each key's value of sub-env i, keys whose ``_key`` mask is False for it left out, the
    ``impacts`` of sub-env i (an empty list where it finished none)."""
    return _SubInfo(info, i)
