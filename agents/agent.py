"""Trained agents: building their env from a config, and loading a saved agent (docs/agents.md).

A run folder (``runs/<name>/``, written by ``agents.training.train``) or a shipped agent's folder
(``agents/pretrained/<name>/``) holds ``model.zip`` (the SB3 model) and ``config.yaml`` (the
resolved training config, with the seed).  ``load_agent(path)`` gives an :class:`Agent` whose
``make_env`` builds the env with the wrappers it was trained with and returns the raw docs/env.md
reward; ``predict`` takes the raw observation.
"""

from __future__ import annotations

import json
import pickle
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Optional

import gymnasium as gym
import numpy as np

import sc_gym
from agents.contact_gate import START_FILE as GATE_START_FILE, ContactGate, GatedModel, gate_settings
from agents.scenario_switch import SwitchedPolicy, check_switch_pair, switch_settings
from sc_gym.physics.params import ConfigError, read_yaml
from sc_gym.env.wrappers import ResidualWrapper

__all__ = ["Agent", "ObsNormalizer", "check_agent", "contact_gate_of", "load_agent", "make_env", "make_vec_env", "make_native_vec_env", "load_config", "algorithm_classes", "ALGOS",
           "PRETRAINED_DIR", "VECTORIZATION_MODES", "CLIP_OBS"]

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
CLIP_OBS = 10.0  # normalized observations are clipped to +-10 (SB3's VecNormalize default)


def algorithm_classes() -> dict:
    """The SB3 class of every algorithm of :data:`ALGOS` (imports Stable-Baselines3)."""
    from stable_baselines3 import PPO, SAC, TD3

    return {"sac": SAC, "td3": TD3, "ppo": PPO}


ALGOS = ("sac", "td3", "ppo")
TASKS = ("position", "speed")
VECTORIZATION_MODES = ("vector_entry_point", "sync", "async")


def load_config(path) -> dict:
    """Read a training config (YAML) and check its fields (ConfigError naming the file and the
    problem: not a readable YAML mapping, a key given twice, a missing or ill-typed field)."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"agent config not found: {p}")
    cfg = read_yaml(p, "agent config")
    for key in ("name", "algo", "task", "env_kwargs"):
        if key not in cfg:
            raise ConfigError(f"agent config {p}: missing field '{key}'")
    if not isinstance(cfg["name"], str) or not cfg["name"]:
        raise ConfigError(f"agent config {p}: name = {cfg['name']!r}: must be a non-empty string")
    if cfg["algo"] not in ALGOS:
        raise ConfigError(f"agent config {p}: algo = {cfg['algo']!r}: must be one of {list(ALGOS)}")
    if cfg["task"] not in TASKS:
        raise ConfigError(f"agent config {p}: task = {cfg['task']!r}: must be one of {list(TASKS)}")
    for key in ("env_kwargs", "wrapper", "hyperparameters", "eval"):
        if key in cfg and not isinstance(cfg[key], dict) and not (key != "env_kwargs" and cfg[key] is None):
            raise ConfigError(f"agent config {p}: {key} = {cfg[key]!r}: must be a mapping")
    if cfg["env_kwargs"].get("task", cfg["task"]) != cfg["task"]:
        raise ConfigError(f"agent config {p}: env_kwargs.task differs from task = {cfg['task']!r}")
    n = cfg.get("n_envs", 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"agent config {p}: n_envs = {n!r}: must be an integer >= 1")
    if cfg.get("vectorization_mode", VECTORIZATION_MODES[0]) not in VECTORIZATION_MODES:
        raise ConfigError(f"agent config {p}: vectorization_mode = {cfg['vectorization_mode']!r}: must be one of "
                          f"{list(VECTORIZATION_MODES)}")
    for key in ("normalize_obs", "normalize_reward", "observe_p_present"):
        if not isinstance(cfg.get(key, False), bool):
            raise ConfigError(f"agent config {p}: {key} = {cfg[key]!r}: must be true or false")
    return cfg


def env_id_of(cfg: dict) -> str:
    """The env id a config names (``env_id``; a config without one, like the v0 agents', is v0)."""
    env_id = cfg.get("env_id", sc_gym.ENV_ID)
    if env_id not in (sc_gym.ENV_ID, sc_gym.ENV_ID_V1):
        raise ConfigError(f"env_id = {env_id!r}: must be {sc_gym.ENV_ID!r} or {sc_gym.ENV_ID_V1!r}")
    return env_id


def make_env(cfg: dict, **env_overrides) -> gym.Env:
    """The env of a config: ``gymnasium.make`` with its env_kwargs (overridable) and its wrapper."""
    kwargs = {**cfg["env_kwargs"], "task": cfg["task"], **env_overrides}
    env = gym.make(env_id_of(cfg), **kwargs)
    w = cfg.get("wrapper") or {}
    if w.get("residual", False):
        env = ResidualWrapper(env, base=w.get("base", "default"), scale=w.get("scale"))
    return observed(cfg, env)


def observed(cfg: dict, env: gym.Env) -> gym.Env:
    """A single env of the config with the observation the config's policy sees: with
    ``observe_p_present: true``, the scenario's "has P" bit appended (as the MPC is told;
    ``sc_gym.env.wrappers.PPresentObservation``, docs/agents.md); else ``env`` itself."""
    if not cfg.get("observe_p_present", False):
        return env
    from sc_gym.env.wrappers import PPresentObservation

    return PPresentObservation(env)


def make_vec_env(cfg: dict, num_envs: int, vectorization_mode: str = "vector_entry_point", **env_overrides):
    """The Gymnasium vector env of a config (``gymnasium.make_vec``), with its wrapper.

    ``vector_entry_point`` (the env's native batched face): the residual wrapper is
    ``sc_gym.env.wrappers.ResidualVectorWrapper`` over the vector env.  ``sync`` / ``async``
    (Gymnasium's vectorizers of single envs): every sub-env gets the single-env
    ``ResidualWrapper``, exactly the env of :func:`make_env`.
    """
    if vectorization_mode not in VECTORIZATION_MODES:
        raise ConfigError(f"vectorization_mode = {vectorization_mode!r}: must be one of {list(VECTORIZATION_MODES)}")
    kwargs = {**cfg["env_kwargs"], "task": cfg["task"], **env_overrides}
    w = cfg.get("wrapper") or {}
    residual = bool(w.get("residual", False))
    base, scale = w.get("base", "default"), w.get("scale")
    if vectorization_mode == "vector_entry_point":
        venv = gym.make_vec(env_id_of(cfg), num_envs=num_envs, vectorization_mode=vectorization_mode, **kwargs)
        if residual:
            try:
                from sc_gym.env.wrappers import ResidualVectorWrapper
            except ImportError:
                venv.close()
                raise ConfigError("a residual config with vectorization_mode = vector_entry_point needs "
                                  "sc_gym.env.wrappers.ResidualVectorWrapper; use vectorization_mode: sync") from None
            venv = ResidualVectorWrapper(venv, base=base, scale=scale)
        if cfg.get("observe_p_present", False):
            from sc_gym.env.wrappers import PPresentVectorObservation

            venv = PPresentVectorObservation(venv)
        return venv
    wrappers = [lambda e: ResidualWrapper(e, base=base, scale=scale)] if residual else []
    if cfg.get("observe_p_present", False):
        wrappers.append(lambda e: observed(cfg, e))
    wrappers = wrappers or None
    return gym.make_vec(env_id_of(cfg), num_envs=num_envs, vectorization_mode=vectorization_mode, wrappers=wrappers,
                        **kwargs)


def make_native_vec_env(cfg: dict, num_envs: int, **env_overrides):
    """The config's native vector env (:func:`make_vec_env` with ``vector_entry_point``), or None
    where its residual base has no vector face (:class:`sc_gym.env.vector.NoVectorFace`: a base without
    a compiled law such as ``vsc_shaped``, which runs on the single env)."""
    from sc_gym.env.vector import NoVectorFace

    try:
        return make_vec_env(cfg, num_envs, "vector_entry_point", **env_overrides)
    except NoVectorFace:
        return None


def contact_gate_of(cfg: dict) -> Optional[ContactGate]:
    """The contact gate of a config's ``contact_gate`` section (:mod:`agents.contact_gate`) on its
    env's observation (the ``gap`` feature's index, built once, and its scale in
    ``configs/env.yaml``), or None without the section."""
    from sc_gym.env.single import env_config

    settings = gate_settings(cfg)
    if settings is None:
        return None
    env = make_env(cfg)
    try:
        names = env.unwrapped.observation_names
    finally:
        env.close()
    return ContactGate.of(settings, names, float(env_config()["observation_scales"]["gap"]))


class ObsNormalizer:
    """The observation normalization an agent was trained with (``normalize_obs: true``): SB3's
    ``VecNormalize`` formula ``clip((obs - mean) / sqrt(var + eps), -clip, clip)`` with the running
    statistics frozen when the model was saved, kept as ``obs_normalizer.npz`` beside ``model.zip``
    (plain arrays: loading needs no env and no pickle)."""

    FILE = "obs_normalizer.npz"

    def __init__(self, mean, var, clip: float, eps: float):
        self.mean, self.var = np.asarray(mean, np.float64), np.asarray(var, np.float64)
        self.clip, self.eps = float(clip), float(eps)

    @classmethod
    def of(cls, vec_normalize) -> "ObsNormalizer":
        """The current statistics of an SB3 ``VecNormalize``."""
        rms = vec_normalize.obs_rms
        return cls(rms.mean.copy(), rms.var.copy(), vec_normalize.clip_obs, vec_normalize.epsilon)

    def save(self, path) -> None:
        """Write the statistics to ``path`` (an .npz; an agent folder's is :attr:`FILE`)."""
        with open(path, "wb") as fh:
            np.savez(fh, mean=self.mean, var=self.var, clip=self.clip, eps=self.eps)

    @classmethod
    def load(cls, folder, shape: Optional[tuple] = None) -> Optional["ObsNormalizer"]:
        """The folder's normalizer, or None when it has none (an agent trained on raw observations).

        Raises ConfigError naming the file when it is not an .npz of the four statistics, or
        (with ``shape``, the observation's) its mean / var do not have that shape."""
        path = Path(folder) / cls.FILE
        if not path.is_file():
            return None
        if not zipfile.is_zipfile(path):  # np.load would try it as a pickle
            raise ConfigError(f"{path}: not an .npz archive (truncated or corrupt); it holds the observation "
                              "statistics of the agent's training (mean, var, clip, eps)")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in ("mean", "var", "clip", "eps") if k not in z.files]
                if not missing:
                    mean, var, clip, eps = z["mean"], z["var"], z["clip"], z["eps"]
        except (zipfile.BadZipFile, zlib.error, EOFError) as exc:  # a member cut or damaged
            raise ConfigError(f"{path}: corrupt .npz archive ({exc})") from None
        except ValueError as exc:  # np.load: a member that is not a .npy array (or an object array)
            raise ConfigError(f"{path}: a member is not a plain .npy array ({exc})") from None
        if missing:
            raise ConfigError(f"{path}: missing array(s) {missing}; an observation normalizer holds mean, var, clip "
                              "and eps")
        numeric = all(np.issubdtype(a.dtype, np.number) for a in (mean, var, clip, eps))
        if not numeric or clip.shape != () or eps.shape != () or mean.shape != var.shape:
            raise ConfigError(f"{path}: mean {mean.shape} and var {var.shape} must be numeric arrays of one "
                              f"shape, clip {clip.shape} and eps {eps.shape} numbers")
        if shape is not None and mean.shape != tuple(shape):
            raise ConfigError(f"{path}: statistics of shape {mean.shape}, but the agent's observations have "
                              f"shape {tuple(shape)}")
        if not (np.isfinite(mean).all() and np.isfinite(var).all() and (var >= 0).all()):
            raise ConfigError(f"{path}: mean and var must be finite and var >= 0")
        if not (np.isfinite(clip) and clip > 0 and np.isfinite(eps) and eps > 0):
            raise ConfigError(f"{path}: clip = {clip} and eps = {eps} must be finite numbers > 0")
        return cls(mean, var, float(clip), float(eps))

    def __call__(self, obs) -> np.ndarray:
        return np.clip((np.asarray(obs) - self.mean) / np.sqrt(self.var + self.eps), -self.clip, self.clip).astype(
            np.float32)


class Agent:
    """A trained policy with the env it was trained on.

    Attributes
    ----------
    name : str
        The agent's folder name (``<config name>_seed<N>`` for a training run, the shipped agent's
        folder otherwise); the evaluation's ``agent:<name>``.
    task : str
    config : dict
        The resolved training config (algo, env kwargs, wrapper, hyperparameters, seed).
    """

    def __init__(self, model, config: dict, path: Path, obs_normalizer: Optional[ObsNormalizer] = None,
                 start_model=None, p_present_agent: Optional["Agent"] = None):
        self.model = model
        self.obs_normalizer = obs_normalizer
        #: with a ``contact_gate`` config section: the policy and its start behind the gate
        #: (:class:`agents.contact_gate.GatedModel`), which ``predict`` then uses; else None
        self.gated = None
        settings = gate_settings(config)
        if settings is not None:
            if start_model is None:
                raise ConfigError(f"agent {Path(path)}: its config has a contact_gate section, so it needs its start's model")
            self.gated = GatedModel(model, start_model, contact_gate_of(config), obs_normalizer)
        #: with a ``scenario_switch`` config section: this policy when P is absent, ``p_present_agent``
        #: when it is present (:class:`agents.scenario_switch.SwitchedPolicy`); else None
        self.switched = None
        if switch_settings(config) is not None:
            if p_present_agent is None:
                raise ConfigError(f"agent {Path(path)}: its config has a scenario_switch section, so it needs the "
                                  "agent that acts when P is present")
            self.switched = SwitchedPolicy(self._own_action, p_present_agent,
                                           p_present_agent.config.get("observe_p_present", False))
        self.config = config
        self.path = Path(path)
        # the folder's name: unique per run (runs/<name>_seed<N>) and per shipped agent
        self.name = self.path.resolve().name
        self.task = config["task"]

    def make_env(self, **env_overrides) -> gym.Env:
        """The env with the agent's wrappers; env kwargs such as ``impact``, ``randomize``,
        ``scenario`` are overridable."""
        return make_env(self.config, **env_overrides)

    def predict(self, obs, deterministic: bool = True) -> np.ndarray:
        """The action for an observation (or a batch), normalized as in training first (behind the
        contact gate, the start's action inside its window; with a scenario switch, the inner
        agent's on the observations whose ``p_present`` bit is 1: docs/agents.md)."""
        if self.switched is not None:
            return self.switched.predict(obs, deterministic=deterministic)
        return self._own_action(obs, deterministic)

    def _own_action(self, obs, deterministic: bool = True) -> np.ndarray:
        """This agent's own policy (behind its contact gate, if any) on the raw observation."""
        if self.gated is not None:
            return self.gated.predict(obs, deterministic=deterministic)[0]
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer(obs)
        action, _ = self.model.predict(obs, deterministic=deterministic)
        return action

    def __repr__(self) -> str:
        return f"Agent({self.name!r}, task={self.task!r}, algo={self.config['algo']!r}, path={str(self.path)!r})"


def _saved_model_data(path: Path) -> dict:
    """The class parameters SB3 saved in ``model.zip`` (its ``data`` member: the policy class and
    the spaces), read the way ``BaseAlgorithm.load`` reads them; ConfigError naming the file when
    it is not a complete, readable SB3 archive."""
    from stable_baselines3.common.save_util import json_to_data

    try:
        with zipfile.ZipFile(path) as archive:
            damaged = archive.testzip()  # every member's CRC: a cut or altered archive
            names = archive.namelist()
            missing = [m for m in ("data", "policy.pth") if m not in names]
            if damaged is None and not missing:
                text = archive.read("data").decode("utf-8")
    except zipfile.BadZipFile as exc:
        raise ConfigError(f"{path}: not a zip archive ({exc}; truncated or corrupt?); model.zip is the SB3 "
                          "model saved by agents.training.train") from None
    except (zlib.error, EOFError) as exc:
        raise ConfigError(f"{path}: corrupt zip archive ({exc})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: its 'data' member is not UTF-8 JSON (corrupt?)") from None
    if damaged is not None:
        raise ConfigError(f"{path}: member {damaged!r} is damaged (bad CRC); the archive is corrupt")
    if missing:
        raise ConfigError(f"{path}: missing member(s) {missing} (truncated or incomplete?); an SB3 model.zip "
                          "holds data and policy.pth")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a member SB3 cannot deserialize is told below, by name
            data = json_to_data(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: its 'data' member is not valid JSON ({exc})") from None
    unreadable = [k for k in ("policy_class", "observation_space", "action_space") if k not in data]
    if unreadable:
        raise ConfigError(f"{path}: {unreadable} missing or not deserializable from its 'data' member (saved by "
                          "another Stable-Baselines3 / Python version, or corrupt?)")
    return data


def _check_fit(p: Path, cfg: dict, data: dict, algo_classes: dict) -> None:
    """The saved model is of the config's algorithm, and its spaces are the config's env's."""
    saved = data["policy_class"]
    cls = algo_classes[cfg["algo"]]
    if not isinstance(saved, type) or saved not in cls.policy_aliases.values():
        of = [a for a, c in algo_classes.items() if saved in c.policy_aliases.values()]
        what = f"a {of[0]} model" if of else "a model"
        raise ConfigError(f"agent folder {p}: model.zip holds {what} ({getattr(saved, '__name__', saved)}) but "
                          f"config.yaml says algo = {cfg['algo']!r}")
    env = make_env(cfg)
    try:
        obs_space, act_space = env.observation_space, env.action_space
    finally:
        env.close()
    env_of = (f"{env_id_of(cfg)}, task = {cfg['task']!r}, env_kwargs {cfg['env_kwargs']}")
    if tuple(data["observation_space"].shape) != tuple(obs_space.shape):
        raise ConfigError(f"agent folder {p}: model.zip's policy takes observations of shape "
                          f"{tuple(data['observation_space'].shape)}, but the env of config.yaml ({env_of}) gives "
                          f"{tuple(obs_space.shape)}: the config is not the model's (another task, env version or rig?)")
    if data["action_space"] != act_space:
        raise ConfigError(f"agent folder {p}: model.zip's action space {data['action_space']} is not the env's "
                          f"{act_space} (config.yaml: {env_of})")


def check_agent(path) -> tuple:
    """Everything :func:`load_agent` checks before it loads the weights: the folder, the config's
    fields, the archive (complete, of the config's algorithm), the policy's spaces against the
    config's env (built once), the observation normalizer (shape, values).  Each failure is a
    ConfigError naming the file; returns ``(config, normalizer)``.  Cheap enough for a command to
    run on every agent folder before it starts (no weights are read)."""
    p = Path(path)
    if not p.is_dir():
        raise ConfigError(f"agent folder {p} is not a folder" if p.exists() else f"agent folder {p} not found")
    if not (p / "model.zip").is_file() or not (p / "config.yaml").is_file():
        raise ConfigError(f"agent folder {p} must hold model.zip and config.yaml (a runs/<name>/ folder of "
                          "agents.training.train or a shipped agent in agents/pretrained/)")
    cfg = load_config(p / "config.yaml")
    data = _saved_model_data(p / "model.zip")
    _check_fit(p, cfg, data, algorithm_classes())
    normalizer = ObsNormalizer.load(p, shape=data["observation_space"].shape)
    if cfg.get("normalize_obs", False) and normalizer is None:
        raise ConfigError(f"agent folder {p}: its config has normalize_obs: true but {ObsNormalizer.FILE} is missing")
    if gate_settings(cfg) is not None:  # the start behind the contact gate: the same checks as model.zip's
        start = p / GATE_START_FILE
        if not start.is_file():
            raise ConfigError(f"agent folder {p}: its config has a contact_gate section but {GATE_START_FILE} "
                              "(the start's model, docs/agents.md) is missing")
        _check_fit(p, cfg, _saved_model_data(start), algorithm_classes())
    switch = switch_settings(cfg)
    if switch is not None:  # the agent that acts when P is present: a whole agent folder, checked as this one
        inner = p / switch["p_present"]
        if not inner.is_dir():
            raise ConfigError(f"agent folder {p}: its config has scenario_switch.p_present = {switch['p_present']!r} "
                              f"but {inner} is not a folder")
        inner_cfg, _ = check_agent(inner)
        check_switch_pair(cfg, inner_cfg, f"agent folder {inner}")
    return cfg, normalizer


def load_agent(path) -> Agent:
    """Load an agent from a run folder or a shipped agent's folder (``model.zip`` + ``config.yaml``).

    Everything is checked at load (:func:`check_agent`), then the weights are read; each failure
    is a ConfigError naming the file."""
    import torch

    p = Path(path)
    cfg, normalizer = check_agent(p)
    torch.set_num_threads(1)
    files = ["model.zip"] + ([GATE_START_FILE] if gate_settings(cfg) is not None else [])
    models = [_load_model(p / f, cfg) for f in files]
    switch = switch_settings(cfg)
    inner = load_agent(p / switch["p_present"]) if switch is not None else None
    return Agent(models[0], cfg, p, normalizer, start_model=models[1] if len(models) > 1 else None,
                 p_present_agent=inner)


def _load_model(path: Path, cfg: dict):
    """The SB3 model of ``path`` (checked by :func:`check_agent`); ConfigError naming the file."""
    try:
        model = algorithm_classes()[cfg["algo"]].load(str(path), device="cpu")
    except (pickle.UnpicklingError, EOFError) as exc:  # torch.load of a damaged .pth member
        first = str(exc).split(". ")[0].splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{path}: a parameter file (.pth) cannot be unpickled (corrupt?): {first}") from None
    except RuntimeError as exc:  # torch: a .pth that is not a torch archive, or weights of other shapes
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{path}: its parameters cannot be loaded: {first}") from None
    return model


def shipped_agents(task: Optional[str] = None) -> list:
    """Folders of the agents shipped in ``agents/pretrained`` (of one task, or all)."""
    out = []
    if PRETRAINED_DIR.is_dir():
        for d in sorted(PRETRAINED_DIR.iterdir()):
            if (d / "config.yaml").is_file() and (d / "model.zip").is_file():
                if task is None or load_config(d / "config.yaml")["task"] == task:
                    out.append(d)
    return out
