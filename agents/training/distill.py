"""Expert distillation: behaviour cloning, then DAgger, from the MPC into a residual PPO policy
(docs/agents.md, "Distillation").

The student is the SB3 policy of the fine-tuning config, a residual over the config's base (e.g.
``lqr_reward``): its action ``a`` gives the current ``clip(u_base + scale a)``.  The label of a
visited state is the residual that makes the student's current the expert's,
``clip((u_expert - u_base) / scale, -1, 1)``; behaviour cloning fits the policy's mean (its
deterministic action) to it by least squares, on observations normalized with the statistics of
the first round's data (saved with the model, :class:`agents.agent.ObsNormalizer`).

DAgger (Ross et al. 2011): round 0 rolls out the expert (the residual that reproduces it), every
later round rolls out the current student, labels the states it visits with the expert and
aggregates; the student is refitted on everything after every round.  The distilled policy is
the round's student that validates best (:func:`select_round`): a later round is not always a
better one.  The expert and the base
are evaluated together at every step by :class:`ExpertShadow`, a controller of the
docs/simulation.md protocol that the env runs as its (slow-path) residual base, so the expert sees
exactly the plant state, the reference states and the previous applied current of the student's
episode.  The episodes cycle through the impact models on randomized plants; their seeds are
training seeds (below the validation range), and each episode's labels are cached as one
``.npz`` (written atomically), so an interrupted labelling job resumes where it stopped.

At inference a distilled agent never calls the expert: it is an ordinary residual PPO agent.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from sc_gym.physics.params import ConfigError

__all__ = ["EXPERTS", "ExpertShadow", "DistillSettings", "episode_seeds", "impact_cycle", "label_episode", "label_round",
           "load_labels", "obs_statistics", "fit_policy", "hold_weights", "policy_mean", "select_round", "distill"]

#: the expert of each task (``baselines.make`` names)
EXPERTS = {"position": "mpc", "speed": "mpc_speed"}
#: labelling episodes' seeds: 200,000 + 10,000 seed + 1,000 round + i (training seeds, below validation's)
LABEL_SEED0 = 200_000


class ExpertShadow:
    """A residual base that also evaluates an expert at every step.

    ``current`` returns the base's current; :meth:`labels` gives ``(u_base, u_expert)`` (A) at an
    instant, each solved once per instant (the env calls ``current`` again inside its step: the
    cached values are returned, so the expert's warm start moves one step per control step).  The
    states are the base's followed by the expert's; both see the applied current in ``derivative``.
    """

    def __init__(self, base, expert):
        self.base, self.expert = base, expert
        self.task = base.task
        self.name = f"{base.name}+{expert.name}"
        self.nb = int(base.n_states)
        self.n_states = self.nb + int(expert.n_states)
        self._tau = None
        self._u = (0.0, 0.0)

    def initial_state(self, plant):
        self._tau = None
        return np.concatenate([np.asarray(self.base.initial_state(plant), float).reshape(-1),
                               np.asarray(self.expert.initial_state(plant), float).reshape(-1)])

    def derivative(self, tau, xc, plant, u_applied):
        xc = np.asarray(xc, float)
        return np.concatenate([np.asarray(self.base.derivative(tau, xc[:self.nb], plant, u_applied), float).reshape(-1),
                               np.asarray(self.expert.derivative(tau, xc[self.nb:], plant, u_applied), float).reshape(-1)])

    def labels(self, tau, xc, plant) -> tuple:
        """``(u_base, u_expert)`` in A at ``tau`` (each computed once per instant)."""
        if self._tau != float(tau):
            xc = np.asarray(xc, float)
            self._u = (float(self.base.current(tau, xc[:self.nb], plant)),
                       float(self.expert.current(tau, xc[self.nb:], plant)))
            self._tau = float(tau)
        return self._u

    def current(self, tau, xc, plant):
        return self.labels(tau, xc, plant)[0]


@dataclass(frozen=True)
class DistillSettings:
    """A config's ``distill`` section.

    Attributes
    ----------
    expert : str
        ``baselines.make`` name of the expert (default: the task's MPC, :data:`EXPERTS`).
    rounds : int
        DAgger rounds after the expert's round 0.
    episodes : int
        Episodes per round (each 1000 steps on the lab task), cycling through the impact models.
    epochs : int
        Behaviour-cloning epochs after each round (over the aggregated data).
    batch_size : int
    learning_rate : float
        Adam's step size of the behaviour cloning.
    beta : float
        DAgger's mixture: round r >= 1 executes ``beta**r a_expert + (1 - beta**r) a_student``
        (0: the student alone, as in round 1 of plain DAgger), so the early students, fitted on
        the expert's states only, do not drive the plant far from them.
    input_noise : float
        Standard deviation of the Gaussian noise added to every minibatch's normalized
        observations in the behaviour cloning (0: none).  Training with input noise is a
        Tikhonov penalty on the fit's gradient (Bishop 1995): it smooths the student where the
        data leave it free, e.g. along the rod's modal features of the holding phase.
    hold_weight : float
        Weight of the labels of an episode's second half (``tau_frac > 0.5``: the crank holds its
        target, or its speed) relative to the first half's in the least squares (1: equal).  The
        holding phase's labels are small, and its fit error is what ripples the current there.
    """

    expert: str
    rounds: int = 3
    episodes: int = 16
    epochs: int = 60
    batch_size: int = 1024
    learning_rate: float = 1e-3
    beta: float = 0.0
    input_noise: float = 0.0
    hold_weight: float = 1.0

    @classmethod
    def of(cls, cfg: dict) -> "DistillSettings":
        d = dict(cfg.get("distill") or {})
        allowed = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(d) - allowed)
        if unknown:
            raise ConfigError(f"config '{cfg.get('name')}': distill field(s) {unknown} unknown; allowed: {sorted(allowed)}")
        d.setdefault("expert", EXPERTS[cfg["task"]])
        for key in ("rounds", "episodes", "epochs", "batch_size"):
            v = d.get(key, getattr(cls, key))
            low = 0 if key == "rounds" else 1
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ConfigError(f"config '{cfg.get('name')}': distill.{key} = {v!r}: must be a whole number >= {low}")
        lr = d.get("learning_rate", cls.learning_rate)
        if isinstance(lr, bool) or not isinstance(lr, (int, float)) or not lr > 0:
            raise ConfigError(f"config '{cfg.get('name')}': distill.learning_rate = {lr!r}: must be a number > 0")
        beta = d.get("beta", cls.beta)
        if isinstance(beta, bool) or not isinstance(beta, (int, float)) or not 0 <= beta < 1:
            raise ConfigError(f"config '{cfg.get('name')}': distill.beta = {beta!r}: must be a number in [0, 1)")
        for key, ok, bound in (("input_noise", lambda v: v >= 0, ">= 0"), ("hold_weight", lambda v: v > 0, "> 0")):
            v = d.get(key, getattr(cls, key))
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or not ok(v):
                raise ConfigError(f"config '{cfg.get('name')}': distill.{key} = {v!r}: must be a number {bound}")
        return cls(**d)


def episode_seeds(seed: int, round_: int, episodes: int) -> list:
    """The labelling episodes' seeds of a training seed's round (training seeds, < 500,000)."""
    if not (0 <= round_ < 10 and episodes <= 1000 and 0 <= seed < 30):
        raise ConfigError(f"distill: seed {seed}, round {round_}, {episodes} episodes: labelling seeds need seed < 30, "
                          "round < 10 and episodes <= 1000 (they stay below the validation seeds)")
    return [LABEL_SEED0 + 10_000 * seed + 1_000 * round_ + i for i in range(episodes)]


def _shadow_env(cfg: dict, impact: str, expert_name: str):
    """The config's env with one impact model, run as a residual over :class:`ExpertShadow`."""
    import gymnasium as gym

    import baselines
    from agents.agent import env_id_of, observed
    from sc_gym.env.single import env_scenario, residual_base
    from sc_gym.env.wrappers import ResidualWrapper

    w = cfg.get("wrapper") or {}
    if not w.get("residual"):
        raise ConfigError(f"config '{cfg['name']}': distillation needs a residual config (wrapper.residual: true)")
    env = gym.make(env_id_of(cfg), **{**cfg["env_kwargs"], "task": cfg["task"], "impact": impact})
    core = env.unwrapped
    base = residual_base(core, w.get("base", "default"))
    expert = baselines.make(expert_name, core.model, scenario=env_scenario(core), current_limit=core.current_limit)
    shadow = ExpertShadow(base, expert)
    return observed(cfg, ResidualWrapper(env, base=shadow, scale=w.get("scale"))), shadow


def label_episode(cfg: dict, impact: str, seed: int, expert_name: str, policy: Optional[Callable] = None,
                  beta: float = 0.0) -> dict:
    """One labelled episode.  ``policy(obs) -> action`` drives it (None: the expert, through the
    residual that reproduces it), mixed with the expert's action by ``beta`` (the executed action
    is ``beta a_expert + (1 - beta) a_policy``); every visited state is labelled.

    A student of an early round can drive the plant so far off course that the expert cannot solve
    there (the MPC's linearization overflows): the episode then ends at the first state the expert
    cannot label, and ``expert_failed_at`` gives that step (-1: every state was labelled).

    Returns a dict of arrays: ``obs`` (raw observations), ``u_base``, ``u_expert`` (A), and the
    scalars ``cost`` (-return so far), ``seed``, ``impact``, ``expert_failed_at``."""
    env, shadow = _shadow_env(cfg, impact, expert_name)
    core = env.unwrapped
    scale = env.get_wrapper_attr("scale")
    obs, _ = env.reset(seed=int(seed))
    rows_obs, ub, ue = [], [], []
    ret, done, failed_at = 0.0, False, -1
    while not done:
        try:
            u_b, u_e = shadow.labels(core.tau, core.controller_state, core.plant_state)
        except (ValueError, ArithmeticError):  # incl. LinAlgError: no label off course
            u_b = u_e = float("nan")
        if not (np.isfinite(u_b) and np.isfinite(u_e)):
            failed_at = len(ub)
            break
        rows_obs.append(obs)
        ub.append(u_b)
        ue.append(u_e)
        a = np.array([np.clip((u_e - u_b) / scale, -1.0, 1.0)], np.float32)
        if policy is not None:
            a = (beta * a + (1.0 - beta) * np.asarray(policy(obs), np.float32).reshape(1)).astype(np.float32)
        obs, r, term, trunc, _ = env.step(a)
        ret += r
        done = term or trunc
    env.close()
    if failed_at >= 0:
        import warnings

        warnings.warn(f"distill: expert {expert_name!r} could not label step {failed_at} of episode seed {seed} "
                      f"({impact}); the episode's labels end there", RuntimeWarning, stacklevel=2)
    return dict(obs=np.asarray(rows_obs, np.float32).reshape((len(rows_obs),) + np.shape(obs)), u_base=np.asarray(ub, float),
                u_expert=np.asarray(ue, float), cost=-ret, seed=int(seed), impact=impact, scale=scale,
                expert_failed_at=failed_at)


def _label_job(job):
    cfg, impact, seed, expert_name, path, policy_file, beta = job
    import torch

    torch.set_num_threads(1)
    policy = None
    if policy_file is not None:
        from stable_baselines3 import PPO

        from agents.agent import ObsNormalizer

        model = PPO.load(policy_file, device="cpu")
        norm = ObsNormalizer.load(Path(policy_file).parent)  # None: a student without normalization
        policy = lambda obs: model.predict(norm(obs) if norm else obs, deterministic=True)[0]  # noqa: E731
    ep = label_episode(cfg, impact, seed, expert_name, policy, beta)
    from agents.evaluation.suite_run import write_atomic

    write_atomic(Path(path), lambda tmp: np.savez(tmp, **ep))  # a stopped job leaves no half file
    return path


def impact_cycle(cfg: dict) -> tuple:
    """The impact models the labelling episodes cycle through: the config env's one model, its
    list, or all four for ``impact: random``."""
    from sc_gym.env.single import impact_choices

    return impact_choices(cfg["env_kwargs"].get("impact", "random"))


def label_round(cfg: dict, folder: Path, round_: int, seeds: Sequence[int], expert_name: str,
                policy_file: Optional[Path] = None, workers: int = 1, beta: float = 0.0) -> list:
    """Label one DAgger round (resumable): one ``round<r>/seed<s>.npz`` per episode in ``folder``;
    episodes already on disk are kept.  Episode i runs impact model ``cycle[i % len(cycle)]`` of
    :func:`impact_cycle`."""
    cycle = impact_cycle(cfg)
    out = Path(folder) / f"round{round_}"
    out.mkdir(parents=True, exist_ok=True)
    jobs, paths = [], []
    for i, s in enumerate(seeds):
        p = out / f"seed{s}.npz"
        paths.append(p)
        if not p.is_file():
            jobs.append((cfg, cycle[i % len(cycle)], int(s), expert_name, str(p),
                         None if policy_file is None else str(policy_file), float(beta)))
    if jobs:
        if workers > 1:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
                for _ in pool.imap_unordered(_label_job, jobs):
                    pass
        else:
            for job in jobs:
                _label_job(job)
    return paths


def load_labels(paths: Sequence[Path]) -> dict:
    """The aggregated data of labelled episodes: ``obs``, ``u_base``, ``u_expert``, ``cost`` (per
    episode), ``scale``."""
    parts = [np.load(p, allow_pickle=False) for p in paths]
    scale = float(parts[0]["scale"])
    return dict(obs=np.concatenate([z["obs"] for z in parts]), u_base=np.concatenate([z["u_base"] for z in parts]),
                u_expert=np.concatenate([z["u_expert"] for z in parts]),
                cost=np.array([float(z["cost"]) for z in parts]), scale=scale)


def obs_statistics(obs: np.ndarray, clip: float, eps: float = 1e-8):
    """An :class:`agents.agent.ObsNormalizer` of the data's per-feature mean and variance."""
    from agents.agent import ObsNormalizer

    obs = np.asarray(obs, np.float64)
    return ObsNormalizer(obs.mean(axis=0), obs.var(axis=0), clip, eps)


def policy_mean(policy, obs_t, feature_noise: Optional[Callable] = None):
    """The SB3 actor-critic policy's action mean (its deterministic action before the Box clip);
    ``feature_noise(shape)``, if given, is added to the policy's input features (the normalized
    observation, and a features extractor's added ones, :mod:`agents.features`)."""
    features = policy.extract_features(obs_t, policy.pi_features_extractor)
    if feature_noise is not None:
        features = features + feature_noise(features.shape)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


def fit_policy(policy, obs_n: np.ndarray, target: np.ndarray, epochs: int, batch_size: int, learning_rate: float,
               seed: int = 0, input_noise: float = 0.0, weights: Optional[np.ndarray] = None) -> float:
    """Behaviour cloning: fit ``policy``'s action mean to ``target`` (rows of actions in [-1, 1])
    on normalized observations by Adam on the (``weights``-weighted, mean 1) mean squared error,
    with Gaussian noise of std ``input_noise`` added to each minibatch's input features (the
    normalized observations, and a features extractor's added ones, :mod:`agents.features`); the critic
    and ``log_std`` are left alone.  Returns the final epoch's mean loss."""
    import torch

    gen = torch.Generator().manual_seed(int(seed))
    x = torch.as_tensor(obs_n, dtype=torch.float32)
    y = torch.as_tensor(np.asarray(target, np.float32).reshape(len(target), -1))
    w = torch.ones((len(y), 1)) if weights is None else torch.as_tensor(np.asarray(weights, np.float32).reshape(-1, 1))
    w = w / w.mean()
    params = (list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
              + list(policy.pi_features_extractor.parameters()))
    opt = torch.optim.Adam(params, lr=learning_rate)
    n = len(x)
    loss_epoch = float("nan")
    # on the policy's input features (for SB3's flatten extractor: the observation)
    noise = (lambda shape: float(input_noise) * torch.randn(shape, generator=gen)) if input_noise > 0 else None
    for epoch in range(int(epochs)):
        lr = learning_rate * (1.0 - epoch / max(int(epochs), 1)) + 0.05 * learning_rate * epoch / max(int(epochs), 1)
        for group in opt.param_groups:
            group["lr"] = lr
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for k in range(0, n, batch_size):
            idx = perm[k:k + batch_size]
            loss = (w[idx] * (policy_mean(policy, x[idx], noise) - y[idx]) ** 2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        loss_epoch = total / n
    return loss_epoch


def hold_weights(obs: np.ndarray, tau_frac: int, hold_weight: float) -> Optional[np.ndarray]:
    """Per-label weights: ``hold_weight`` where the raw observation's feature ``tau_frac`` (its
    column) exceeds 0.5, 1 before (None where ``hold_weight`` is 1: equal weights)."""
    if hold_weight == 1.0:
        return None
    return np.where(np.asarray(obs)[:, tau_frac] > 0.5, float(hold_weight), 1.0)


def distill(cfg: dict, model, seed: int, folder: Path, workers: int = 1, log: Callable = print):
    """BC + DAgger of ``model``'s policy (an SB3 PPO built by ``agents.training.train.build_model``)
    from the config's expert; labels cached under ``folder/labels``.  A resumed run labels only
    what is missing and reloads a round's student instead of refitting it where that student was
    fitted for the config's residual and the next round is labelled, so its fits start from the
    same weights as the first time; a config whose scale or fit settings changed refits every
    round on the same states (the labels are currents and do not depend on the scale).  The policy is then the
    round's student that validates best (:func:`select_round`).  Returns the observation
    normalizer the policy was fitted with; the model's policy is changed in place."""
    from agents.agent import CLIP_OBS, make_env
    from agents.features import set_feature_statistics

    st = DistillSettings.of(cfg)
    folder = Path(folder)
    labels = folder / "labels"
    env = make_env(cfg)
    scale = float(env.get_wrapper_attr("scale"))  # the config's A per unit action (the labels' own may be an earlier config's)
    tau_frac = env.unwrapped.observation_names.index("tau_frac")
    env.close()
    paths = []
    norm = None
    policy_file = None
    for r in range(st.rounds + 1):
        seeds = episode_seeds(seed, r, st.episodes)
        paths += label_round(cfg, labels, r, seeds, st.expert, policy_file, workers, beta=st.beta ** r if r else 0.0)
        data = load_labels(paths)
        if norm is None:
            norm = obs_statistics(data["obs"], CLIP_OBS)
            norm.save(folder / "obs_normalizer.npz")
            set_feature_statistics(model.policy, norm, data["obs"])  # a features extractor's (agents.features)
        this = load_labels(paths[-len(seeds):])
        nxt = [labels / f"round{r + 1}" / f"seed{s}.npz" for s in episode_seeds(seed, r + 1, st.episodes)] \
            if r < st.rounds else []
        student_file = folder / f"student_round{r}.zip"
        if nxt and all(p.is_file() for p in nxt) and _fitted_for(student_file, cfg):
            # a resumed run: this round's student exists and labelled the next round; the next fit
            # starts from its weights, as it did the first time
            from stable_baselines3 import PPO

            model.policy.load_state_dict(PPO.load(str(student_file), device="cpu").policy.state_dict())
            policy_file = student_file
            log(f"distill round {r}: {len(seeds)} episodes (mean cost {this['cost'].mean():.4f}), fitted before")
            continue
        target = np.clip((data["u_expert"] - data["u_base"]) / scale, -1.0, 1.0)
        loss = fit_policy(model.policy, norm(data["obs"]), target, st.epochs, st.batch_size, st.learning_rate,
                          seed=seed + 17 * r, input_noise=st.input_noise,
                          weights=hold_weights(data["obs"], tau_frac, st.hold_weight))
        log(f"distill round {r}: {len(seeds)} episodes (mean cost {this['cost'].mean():.4f}), {len(data['obs'])} "
            f"labels, BC mse {loss:.3e}")
        policy_file = student_file
        model.save(str(policy_file))
        _residual_of(policy_file).write_text(json.dumps(_residual(cfg)), encoding="utf-8")
    select_round(cfg, model, folder, st.rounds, norm, log)
    return norm


def _residual(cfg: dict) -> dict:
    """What a round's student was fitted for: the residual (base, scale) and the behaviour
    cloning's settings."""
    w = cfg.get("wrapper") or {}
    st = DistillSettings.of(cfg)
    fit = {k: getattr(st, k) for k in ("epochs", "batch_size", "learning_rate", "input_noise", "hold_weight")}
    out = {"base": w.get("base", "default"), "scale": w.get("scale"), "fit": fit}
    pk = (cfg.get("hyperparameters") or {}).get("policy_kwargs") or {}
    if pk.get("features_extractor"):  # another input layer: a student of another extractor is not a candidate
        out["features"] = {"name": pk["features_extractor"], "kwargs": pk.get("features_extractor_kwargs") or {}}
    return out


def _residual_of(policy_file: Path) -> Path:
    """The sidecar naming the residual (base, scale) and the fit settings a round's student was
    fitted for."""
    return Path(policy_file).with_suffix(".residual.json")


def _fitted_for(policy_file: Path, cfg: dict) -> bool:
    """A round's student exists and was fitted for the config's residual and fit settings."""
    side = _residual_of(policy_file)
    return (Path(policy_file).is_file() and side.is_file()
            and json.loads(side.read_text(encoding="utf-8")) == _residual(cfg))


def select_round(cfg: dict, model, folder: Path, rounds: int, norm, log: Callable = print) -> int:
    """DAgger's output: the round's student with the best validation (Ross et al. 2011 return the
    best policy of the rounds, not the last).  Each ``student_round<r>.zip`` in ``folder`` is run on
    the training's validation seeds; "best" is the fine-tuning's rule
    (:func:`agents.training.validation.selection_key`): success on every validation episode first,
    then the lower mean cost.  The chosen student's weights are loaded into ``model``; the costs go
    to ``folder/validation.csv``.  Only students fitted for the config's residual (base and
    scale) and fit settings, in each student's ``.residual.json``, are candidates; the last
    round's always is.
    Returns the chosen round."""
    import csv

    from stable_baselines3 import PPO

    from agents.training.validation import make_validation_env, selection_key, validation_episodes, validation_seeds

    seeds = validation_seeds(cfg)
    venv = make_validation_env(cfg, len(seeds))
    rows, best = [], None
    try:
        for r in range(rounds + 1):
            f = folder / f"student_round{r}.zip"
            if not _fitted_for(f, cfg):
                continue  # fitted for another residual or fit (a rerun with a changed config): not a candidate
            student = PPO.load(str(f), device="cpu")
            episodes = validation_episodes(student, venv, seeds, norm)
            mean = float(np.mean([-ep.ret for ep in episodes]))
            success = float(np.mean([ep.success for ep in episodes]))
            rows.append([r, repr(mean), repr(success)])
            key = selection_key(mean, success)
            if best is None or key < best[0]:
                best = (key, r, student)
    finally:
        venv.close()
    with open(folder / "validation.csv", "w", newline="", encoding="utf-8") as fh:
        csv.writer(fh).writerows([["round", "mean_cost", "success", "selected"]]
                                 + [row + [int(row[0] == best[1])] for row in rows])
    _, r_best, student = best
    model.policy.load_state_dict(student.policy.state_dict())
    row = next(x for x in rows if x[0] == r_best)
    log(f"distill: round {r_best}'s student validates best (mean cost {float(row[1]):.4f}, success "
        f"{float(row[2]):.2f}; last round {float(rows[-1][1]):.4f})")
    return r_best
