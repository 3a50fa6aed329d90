"""Fine-tuning by an evolution strategy on the policy's output layer (docs/agents.md, "Fine-tuning
by CMA-ES").

PPO fine-tuning of a distilled start drifts: its gradient noise is larger than the few hundredths
of a percent the start leaves to gain, so no checkpoint validates below the start.  This is the
low-noise alternative: CMA-ES (Hansen 2016, by ``pycma``) on the mean's output layer
(``action_net``: weights and bias, 129 numbers for a 128-unit policy), the hidden layers frozen.

* Every generation samples ``popsize`` output layers around the CMA-ES mean and scores each with
  the deterministic policy (the evaluation's action: the mean, clipped to the action box).
* **Stratified, common random numbers.** The generation draws ``episodes`` training plants (seeds
  below :data:`~agents.training.validation.VALIDATION_SEED_OFFSET`, new ones every generation, so
  no set of plants is fitted), and every candidate runs them under every impact model of the
  config (:func:`impact_groups`), beside the start's layer on the same plants.
* **The worst impact model ranks.** A candidate's score is the largest relative change of its
  mean cost against the start's, over the impact models (:func:`worst_relative_change`): a
  candidate that gains on the mix by losing on one model ranks behind one that gains on each.
* **The tail** (``tail: q``, 0 < q <= 1). A group's change is then the mean of the worst
  ``ceil(q K)`` per-plant relative changes of its K plants, instead of the change of the mean: a
  candidate that gains on most plants by switching a few into a costlier regime (the speed task's
  hard contact, docs/agents.md) ranks by those few.
* **The reference** (``reference``). ``"search"`` (the default): the changes are against the
  layer the search started from. ``"start"``: against the configuration's start (a distilled run's
  distilled policy, run beside the candidates on the same plants), and the search starts from the
  run's model whatever it costs on the rig. A search that continues from an already searched model
  then ranks by the cell the model is worst in against the start: the target "every seed at or
  below its start in every cell".
* **The parameters** (``parameters``). ``"output"`` (the default): the output layer. ``"output+bias"``:
  it and the last hidden layer's bias (257 numbers for 128 units), which moves the hidden units'
  operating points; the layers before run once per step for all candidates, the last one's
  activation once per candidate.
* **The contact gate** (``gated: true``, with a ``contact_gate`` config section): every candidate,
  the rig guard and every validation run behind :mod:`agents.contact_gate`'s gate, the
  configuration's start acting in B's last centimetres before P and in the contact; the run
  ships the start as ``contact_gate/start.zip``.  A search that keeps generation 0 drops the gate
  (its section leaves the run's ``config.yaml``): the run's model acts alone as before.
* **The impact models** (``impacts``: a list). The search scores, guards and validates only on
  those impact models of the config's env (default: all), e.g. ``[gmb, cfm, cfm_emc]`` for the
  policy that a scenario switch (:mod:`agents.scenario_switch`) hands the episodes with P.
* Every ``validate_every`` generations, and at the start and the end, the CMA-ES mean is validated
  on the config's validation seeds; the kept layer is the best validated one, the start included
  (:func:`~agents.training.validation.selection_key`), as for PPO's checkpoints.
* **The nominal rig** (``nominal: true``). The nominal plant is deterministic, one episode per
  impact model. With ``nominal`` it is one more group per impact model in the score (a candidate
  that gains on the randomized plants by losing on the rig ranks by that loss), and a validated
  layer is kept only if its nominal episode under every impact model costs no more than the
  configuration's start's (``search/validation/nominal.csv``): the distilled policy's for a distilled
  run, whose search starts from the distilled policy instead of the PPO checkpoint where that
  checkpoint costs more on the rig (:func:`search_run`). The rig is then a training plant of the search, as
  the one plant of a fixed-plant env is; randomized plants stay the held-out part of the evaluation.

All candidates and plants of one impact model run at once on one native vector env; the frozen
layers run once per step for all of them.

A config asks for it with a ``policy_search`` section (:data:`SEARCH_DEFAULTS`)::

    policy_search: {generations: 30, episodes: 12, sigma: 5.0e-4}

It runs after the config's PPO fine-tuning, from the run's model (its best validated checkpoint),
inside :func:`agents.training.train.train`, or on finished runs::

    python -m agents.training.policy_search runs/sweep/ppo_position_distill_seed*

``sigma`` is CMA-ES's initial step in output-layer weights (the action is in units of the
residual's scale).  The run's model before the search is kept as ``search/start_model.zip``; the
learning curve is ``search/validation/costs.csv`` and the generations ``search/generations.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path
from typing import Sequence

import numpy as np

from agents.contact_gate import START_FILE as GATE_START_FILE, GatedModel, gate_settings
from agents.training.validation import (VALIDATION_SEED_OFFSET, make_validation_env, new_curve, selection_key,
                                        validate_into_curve, validation_seeds)
from sc_gym.physics.params import ConfigError

__all__ = ["SEARCH_DEFAULTS", "search_settings", "searched_config", "impact_groups", "output_layer", "set_output_layer",
           "population_costs", "rig_costs", "worst_relative_change", "cma_es_search", "search_run", "main"]

#: the ``policy_search`` fields and their defaults (``popsize`` None: pycma's, 4 + 3 ln n)
SEARCH_DEFAULTS = {"generations": 30, "episodes": 12, "sigma": 5e-4, "popsize": None, "validate_every": 10,
                   "nominal": False, "tail": None, "reference": "search", "parameters": "output", "gated": False,
                   "impacts": None}

#: what a candidate's change is measured against (``reference``)
REFERENCES = ("search", "start")
#: what the search moves (``parameters``): the output layer, or it and the last hidden layer's bias
PARAMETERS = ("output", "output+bias")


def search_settings(cfg: dict):
    """The config's ``policy_search`` section with its defaults, or None without one (ConfigError
    naming a bad field, its value and what is allowed)."""
    if cfg.get("policy_search") is None:
        return None
    name = cfg.get("name")
    section = cfg["policy_search"]
    if not isinstance(section, dict):
        raise ConfigError(f"config '{name}': policy_search = {section!r}: must be a mapping of "
                          f"{sorted(SEARCH_DEFAULTS)}")
    unknown = sorted(set(section) - set(SEARCH_DEFAULTS))
    if unknown:
        raise ConfigError(f"config '{name}': policy_search field(s) {unknown} unknown; allowed: {sorted(SEARCH_DEFAULTS)}")
    out = {**SEARCH_DEFAULTS, **section}
    for key, v in out.items():
        if key == "tail":
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 1):
                raise ConfigError(f"config '{name}': policy_search.tail = {v!r}: must be a fraction in (0, 1] or null")
        elif key == "sigma":
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and v > 0):
                raise ConfigError(f"config '{name}': policy_search.sigma = {v!r}: must be a number > 0")
        elif key in ("popsize", "impacts") and v is None:
            continue
        elif key == "impacts":
            from sc_gym.env.single import impact_choices

            allowed = impact_choices((cfg.get("env_kwargs") or {}).get("impact", "none"))
            try:  # the env's own rule for a list of models (non-empty, known, distinct)
                chosen = impact_choices(v) if isinstance(v, list) else None
            except ConfigError:
                chosen = None
            if chosen is None or not set(chosen) <= set(allowed):
                raise ConfigError(f"config '{name}': policy_search.impacts = {v!r}: must be a list of distinct impact "
                                  f"models of the config's env ({list(allowed)}), or null for all of them")
        elif key == "parameters":
            if v not in PARAMETERS:
                raise ConfigError(f"config '{name}': policy_search.parameters = {v!r}: must be one of {list(PARAMETERS)}")
        elif key == "reference":
            if v not in REFERENCES:
                raise ConfigError(f"config '{name}': policy_search.reference = {v!r}: must be one of {list(REFERENCES)}")
        elif key in ("nominal", "gated"):
            if not isinstance(v, bool):
                raise ConfigError(f"config '{name}': policy_search.{key} = {v!r}: must be true or false")
        elif isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (2 if key == "popsize" else 1):
            least = 2 if key == "popsize" else 1
            raise ConfigError(f"config '{name}': policy_search.{key} = {v!r}: must be a whole number >= {least}"
                              + (" or null" if key == "popsize" else ""))
    if out["gated"] and gate_settings(cfg) is None:
        raise ConfigError(f"config '{name}': policy_search.gated = true needs a contact_gate section "
                          "(e.g. contact_gate: {distance_m: 0.05})")
    if cfg.get("scenario_switch") is not None:
        raise ConfigError(f"config '{name}': policy_search on a scenario-switched agent: search each of its two "
                          "policies' runs (with policy_search.impacts), then compose them (agents.training.ship --switch)")
    if cfg.get("algo") != "ppo":
        raise ConfigError(f"config '{name}': policy_search needs algo: ppo (an SB3 policy with an action_net), "
                          f"not {cfg.get('algo')!r}")
    return out


def searched_config(cfg: dict, settings: dict) -> dict:
    """The config the search scores and validates on: the config itself, or with ``impacts`` its
    env's impact models narrowed to those (the episodes the searched policy acts in, for the inner
    agent of a scenario switch: agents.scenario_switch)."""
    if settings.get("impacts") is None:
        return cfg
    return {**cfg, "env_kwargs": {**cfg["env_kwargs"], "impact": list(settings["impacts"])}}


def impact_groups(cfg: dict) -> tuple:
    """The impact models the search scores separately: each model of the config's ``impact``
    (``"random"``: all four)."""
    from sc_gym.env.single import impact_choices

    return impact_choices((cfg.get("env_kwargs") or {}).get("impact", "none"))


def _last_hidden(model) -> int:
    """The index in the actor's ``policy_net`` of its last ``Linear``, which must be followed by one
    activation only (SB3's MlpExtractor: Linear, activation, ..., Linear, activation)."""
    import torch

    net = model.policy.mlp_extractor.policy_net
    idx = [i for i, m in enumerate(net) if isinstance(m, torch.nn.Linear)]
    if not idx or len(net) - idx[-1] != 2:
        raise ValueError(f"policy_search.parameters = 'output+bias': the actor {net} does not end in Linear, activation")
    return idx[-1]


def output_layer(model, parameters: str = "output") -> np.ndarray:
    """The searched parameters of an SB3 policy as one vector: its output layer (``action_net``), the
    weights row by row, then the bias; with ``parameters="output+bias"`` then the last hidden
    layer's bias."""
    net = model.policy.action_net
    parts = [net.weight.detach().cpu().numpy().ravel(), net.bias.detach().cpu().numpy()]
    if parameters == "output+bias":
        parts.append(model.policy.mlp_extractor.policy_net[_last_hidden(model)].bias.detach().cpu().numpy())
    return np.concatenate(parts).astype(np.float64)


def set_output_layer(model, w, parameters: str = "output") -> None:
    """Write the vector of :func:`output_layer` back into the policy (in place)."""
    import torch

    tensors = [model.policy.action_net.weight, model.policy.action_net.bias]
    if parameters == "output+bias":
        tensors.append(model.policy.mlp_extractor.policy_net[_last_hidden(model)].bias)
    w = np.asarray(w, np.float64)
    n = sum(t.numel() for t in tensors)
    if w.shape != (n,):
        raise ValueError(f"output layer: {w.shape[0] if w.ndim == 1 else w.shape} numbers, the policy's has {n}")
    with torch.no_grad():
        at = 0
        for t in tensors:
            t.copy_(torch.as_tensor(w[at:at + t.numel()].reshape(t.shape), dtype=t.dtype))
            at += t.numel()


def population_costs(model, venv, normalizer, layers, seeds: Sequence[int], parameters: str = "output",
                     gate=None) -> tuple:
    """Episode costs (-return) of ``model`` with each of the output ``layers`` (rows as
    :func:`output_layer` with ``parameters``) on the plants of ``seeds``: an array
    ``(len(layers), len(seeds))``, and the env steps taken (all sub-envs together).

    ``venv`` is a native vector env of ``len(layers) * len(seeds)`` sub-envs; sub-env ``p * K + k``
    runs layer p on seed k.  The policy is deterministic (its mean, clipped to the action box, as
    ``model.predict(..., deterministic=True)``); a finished sub-env's later rewards are not counted.
    With ``gate`` = ``(ContactGate, start_model)`` the start's action replaces the layer's inside
    the gate's window (:class:`agents.contact_gate.GatedModel`).
    """
    import torch

    layers = np.atleast_2d(np.asarray(layers, np.float64))
    P, K = len(layers), len(seeds)
    if venv.num_envs != P * K:
        raise ValueError(f"population_costs: {venv.num_envs} sub-envs for {P} layers x {K} seeds")
    n_act, n_hid = model.policy.action_net.out_features, model.policy.action_net.in_features
    n_out = n_act * (n_hid + 1)
    weights = layers[:, :n_act * n_hid].reshape(P, n_act, n_hid).astype(np.float32)
    bias = layers[:, n_act * n_hid:n_out].astype(np.float32)
    hidden_shift = None
    if parameters == "output+bias":  # each layer's last hidden bias, as a shift of the model's own
        last = _last_hidden(model)
        own = model.policy.mlp_extractor.policy_net[last].bias.detach().cpu().numpy()
        hidden_shift = torch.as_tensor((layers[:, n_out:] - own).astype(np.float32)[:, None, :])
    elif layers.shape[1] != n_out:
        raise ValueError(f"population_costs: layers of {layers.shape[1]} numbers, the output layer has {n_out}")
    low, high = venv.single_action_space.low, venv.single_action_space.high
    policy = model.policy
    norm = normalizer or (lambda obs: np.asarray(obs, np.float32))
    obs, _ = venv.reset(seed=[int(s) for s in np.tile(np.asarray(seeds), P)])
    ret, running = np.zeros(P * K), np.ones(P * K, dtype=bool)
    steps = 0
    while running.any():
        with torch.no_grad():
            x = torch.as_tensor(norm(obs), dtype=torch.float32)
            features = policy.extract_features(x, policy.pi_features_extractor)
            if hidden_shift is None:
                h = policy.mlp_extractor.forward_actor(features)
            else:  # the last hidden layer's pre-activation once, then each layer's bias shift
                net = policy.mlp_extractor.policy_net
                z = net[:last + 1](features).reshape(P, K, -1)
                h = net[last + 1:](z + hidden_shift)
        mean = np.einsum("pkh,pah->pka", h.numpy().reshape(P, K, -1), weights) + bias[:, None, :]
        action = np.clip(mean.reshape(P * K, n_act), low, high)
        if gate is not None:
            near = gate[0].near(obs)
            if near.any():
                action[near] = gate[1].predict(norm(obs[near]), deterministic=True)[0]
        obs, r, term, trunc, _ = venv.step(action)
        ret[running] += r[running]
        steps += int(running.sum())
        running &= ~(np.asarray(term) | np.asarray(trunc))
    return -ret.reshape(P, K), steps


def rig_costs(cfg: dict, model, normalizer, layer, seed: int, venvs: dict, parameters: str = "output",
              gate=None) -> dict:
    """The nominal plant's episode cost of ``model`` with output ``layer`` under each impact model of
    :func:`impact_groups` (the plant is deterministic: ``seed`` does not change it).  ``venvs``
    caches a one-sub-env nominal vector env per impact model (the caller closes them); ``gate`` as
    for :func:`population_costs`."""
    from agents.agent import make_native_vec_env

    out = {}
    for imp in impact_groups(cfg):
        if imp not in venvs:
            venvs[imp] = make_native_vec_env(cfg, 1, impact=imp, randomize=False)
        out[imp] = float(population_costs(model, venvs[imp], normalizer, [layer], [int(seed)], parameters, gate)[0][0, 0])
    return out


def worst_relative_change(costs: dict, reference: int, tail=None) -> np.ndarray:
    """Per layer, the largest relative change against layer ``reference`` over the groups of
    ``costs`` (group -> array ``(layers, seeds)`` of :func:`population_costs`).  A group's change is
    that of its mean cost, or with ``tail`` (a fraction q) the mean of its worst ``ceil(q K)``
    per-seed relative changes (K seeds)."""
    rel = []
    for c in costs.values():
        if tail is None:
            rel.append(c.mean(axis=1) / c[reference].mean() - 1.0)
        else:
            per_seed = np.sort(c / c[reference] - 1.0, axis=1)
            rel.append(per_seed[:, -int(np.ceil(tail * c.shape[1] - 1e-9)):].mean(axis=1))
    return np.max(rel, axis=0)


def cma_es_search(cfg: dict, settings: dict, model, normalizer, seed: int, val_env, val_seeds: Sequence[int],
                  folder: Path, log=print, rig_reference=None, start_model=None, gate=None) -> dict:
    """Search ``model``'s output layer by CMA-ES (module docstring).  The model is left with the
    best validated layer (the start's if none validated better).  With ``settings["nominal"]`` a
    layer may be kept only if its rig costs (:func:`rig_costs`) are at or below ``rig_reference``
    (impact model -> cost; None: the start layer's).  With ``start_model`` (an SB3 model of the same
    observation normalization: the configuration's start) every candidate's change is against that
    model's cost on the same plants instead of the start layer's.  With ``gate`` (``(ContactGate,
    start_model)``) every candidate, and every validation, runs behind the contact gate.

    Writes ``<folder>/validation/costs.csv`` (the learning curve: env steps of the search, mean
    cost, success, per-seed costs) and ``<folder>/generations.csv`` (per generation: env steps, the
    step size, the best candidate's score and the CMA-ES mean's relative change per group, on that
    generation's plants); with ``settings["nominal"]`` also ``<folder>/validation/nominal.csv``
    (per validation: env steps, the nominal episode's cost per impact model, whether it may be kept).

    Returns ``{"env_steps", "start", "best", "generation", "final_layer"}``: the search's env steps,
    the start's and the kept layer's validation cost, the generation of the kept layer (0: the
    start), and the last CMA-ES mean.
    """
    import cma

    from agents.agent import make_native_vec_env

    params = settings["parameters"]
    w0 = output_layer(model, params)
    opts = {"seed": int(seed) + 1, "verbose": -9}  # pycma: seed 0 would mean "from the clock"
    if settings["popsize"] is not None:
        opts["popsize"] = int(settings["popsize"])
    es = cma.CMAEvolutionStrategy(w0, float(settings["sigma"]), opts)
    K, impacts, nominal = int(settings["episodes"]), impact_groups(cfg), bool(settings["nominal"])
    # the score's groups: (label, impact model, nominal plant?)
    groups = [(imp, imp, False) for imp in impacts] + ([(f"{imp}_nominal", imp, True) for imp in impacts]
                                                      if nominal else [])
    n_layers = es.popsize + 2  # the candidates, the start and the current mean
    venvs, nominal_venvs, start_venvs = {}, {}, {}
    w_start = None if start_model is None else output_layer(start_model, params)

    def group_env(cache: dict, label: str, rows: int, impact: str, on_rig: bool):
        """The group's vector env of ``rows`` plants each (one on the rig), made once per label."""
        if label not in cache:
            cache[label] = make_native_vec_env(cfg, rows * (1 if on_rig else K), impact=impact,
                                               **({"randomize": False} if on_rig else {}))
        return cache[label]

    rng = np.random.default_rng([int(seed), 0xE5])  # the run's plants: its own stream of training seeds
    folder = Path(folder)
    new_curve(folder, val_seeds)
    gens_csv = folder / "generations.csv"
    with open(gens_csv, "w", newline="", encoding="utf-8") as fh:
        csv.writer(fh).writerow(["generation", "env_steps", "sigma", "best_score"]
                                + [f"mean_change_{label}" for label, _, _ in groups])
    if nominal:
        with open(folder / "validation" / "nominal.csv", "w", newline="", encoding="utf-8") as fh:
            csv.writer(fh).writerow(["env_steps"] + [f"nominal_{imp}" for imp in impacts] + ["keepable"])
    best = {"key": (True, float("inf")), "layer": w0, "cost": float("nan"), "generation": 0}
    reference = dict(rig_reference or {})
    steps = 0

    def validate(layer, generation: int) -> float:
        set_output_layer(model, layer, params)
        if gate is None:
            mean, success = validate_into_curve(model, val_env, val_seeds, normalizer, folder, steps)
        else:
            mean, success = validate_into_curve(GatedModel(model, gate[1], gate[0], normalizer), val_env, val_seeds,
                                                None, folder, steps)
        keepable = True
        if nominal:
            costs = rig_costs(cfg, model, normalizer, layer, val_seeds[0], nominal_venvs, params, gate)
            if not reference:
                reference.update(costs)
            keepable = all(costs[imp] <= reference[imp] for imp in impacts)
            with open(folder / "validation" / "nominal.csv", "a", newline="", encoding="utf-8") as fh:
                csv.writer(fh).writerow([steps] + [repr(costs[imp]) for imp in impacts] + [int(keepable)])
        if keepable and selection_key(mean, success) < best["key"]:
            best.update(key=selection_key(mean, success), layer=np.array(layer), cost=mean, generation=generation)
        return mean

    start = validate(w0, 0)
    if not np.isfinite(best["cost"]):  # a start the rig guard refuses is still what is kept if nothing is keepable
        best["cost"] = start
    try:
        for g in range(1, int(settings["generations"]) + 1):
            candidates = es.ask()
            layers = list(candidates) + [w0, es.mean]
            plants = rng.integers(0, VALIDATION_SEED_OFFSET, K)
            costs = {}
            for label, impact, on_rig in groups:
                costs[label], taken = population_costs(model, group_env(venvs, label, n_layers, impact, on_rig),
                                                       normalizer, layers,
                                                       plants[:1] if on_rig else plants, params, gate)
                steps += taken
            scored = costs
            if start_model is not None:  # the configuration's start on the same plants, as one more row
                scored = {}
                for label, impact, on_rig in groups:
                    ref, taken = population_costs(start_model, group_env(start_venvs, label, 1, impact, on_rig),
                                                  normalizer, [w_start], plants[:1] if on_rig else plants, params)
                    steps += taken
                    scored[label] = np.vstack([costs[label], ref])
            score = worst_relative_change(scored, reference=n_layers if start_model is not None else n_layers - 2,
                                          tail=settings["tail"])[:n_layers]
            es.tell(candidates, score[:-2].tolist())
            change = [float(c[-1].mean() / c[-2].mean() - 1.0) for c in costs.values()]
            with open(gens_csv, "a", newline="", encoding="utf-8") as fh:
                csv.writer(fh).writerow([g, steps, repr(float(es.sigma)), repr(float(score[:-2].min()))]
                                        + [repr(c) for c in change])
            log(f"cma-es generation {g}: best score {100 * score[:-2].min():+.4f} %, mean's change "
                + " ".join(f"{label} {100 * c:+.4f} %" for (label, _, _), c in zip(groups, change))
                + f", sigma {es.sigma:.3g}")
            if g % int(settings["validate_every"]) == 0 or g == int(settings["generations"]):
                log(f"cma-es generation {g}: validation {validate(es.mean, g):.5f} (start {start:.5f})")
    finally:
        for v in list(venvs.values()) + list(nominal_venvs.values()) + list(start_venvs.values()):
            v.close()
    set_output_layer(model, best["layer"], params)
    return {"env_steps": steps, "start": start, "best": best["cost"], "generation": best["generation"],
            "final_layer": np.array(es.mean)}


def search_run(run, log=print) -> dict:
    """Run the config's policy search on the run folder ``run`` (its ``model.zip`` and
    ``obs_normalizer.npz``); the kept model becomes ``model.zip``, the one before is kept as
    ``search/start_model.zip``.  A run searched before (``search/result.json``) is left as it is.

    With ``nominal: true`` and a distilled policy (``distill/distilled.zip``: the configuration's
    start), the kept layer must cost no more than the distilled policy on the rig under every impact
    model, and the search starts from the distilled policy where the run's model (PPO's checkpoint)
    costs more there (``start_from``: ``"distilled"``, else ``"model"``).  With ``reference: start``
    the search always starts from the run's model, and the distilled policy runs beside the
    candidates as the reference of their scores.

    Returns the search's result (``search/result.json``): env steps, the start's and the kept
    model's validation cost, the kept generation, ``start_from``."""
    from agents.agent import load_agent

    run = Path(run)
    cfg, settings = _checked_run(run, needs_model=True)
    cfg = searched_config(cfg, settings)
    folder = run / "search"
    if (folder / "result.json").is_file():
        return json.loads((folder / "result.json").read_text(encoding="utf-8"))
    folder.mkdir(parents=True, exist_ok=True)
    if not (folder / "start_model.zip").is_file():  # a search stopped part-way restarts from the same model
        shutil.copyfile(run / "model.zip", folder / "start_model.zip")
    shutil.copyfile(folder / "start_model.zip", run / "model.zip")
    if settings["gated"]:  # the gate's start in the agent's layout, so that the run loads as a gated agent
        (run / GATE_START_FILE).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run / "distill" / "distilled.zip", run / GATE_START_FILE)
    agent = load_agent(run)
    seeds = validation_seeds(cfg)
    model, start_from, reference, distilled, gate = agent.model, "model", None, None, None
    if settings["gated"]:  # the run loaded as a gated agent: its gate, and its start (the distilled policy's copy)
        distilled = agent.gated.start_model
        gate = (agent.gated.gate, distilled)
    elif (settings["nominal"] or settings["reference"] == "start") and (run / "distill" / "distilled.zip").is_file():
        distilled = type(agent.model).load(str(run / "distill" / "distilled.zip"), device="cpu")
    if settings["nominal"] and distilled is not None:
        venvs = {}
        try:
            reference = rig_costs(cfg, distilled, agent.obs_normalizer, output_layer(distilled), seeds[0], venvs)
            own = rig_costs(cfg, agent.model, agent.obs_normalizer, output_layer(agent.model), seeds[0], venvs,
                            gate=gate)
        finally:
            for v in venvs.values():
                v.close()
        if settings["reference"] == "search" and any(own[imp] > reference[imp] for imp in own):
            model, start_from = distilled, "distilled"
            log("the run's model costs more on the rig than its distilled start ("
                + ", ".join(f"{imp} {own[imp]:.4f} > {reference[imp]:.4f}" for imp in own if own[imp] > reference[imp])
                + "): the search starts from the distilled policy")
    start_model = distilled if settings["reference"] == "start" else None  # never searched itself: model is the run's
    val_env = make_validation_env(cfg, len(seeds))
    try:
        res = cma_es_search(cfg, settings, model, agent.obs_normalizer, int(cfg.get("seed", 0)), val_env, seeds,
                            folder, log=log, rig_reference=reference, start_model=start_model, gate=gate)
    finally:
        val_env.close()
    if res["generation"] > 0 or start_from == "distilled":
        model.save(str(folder / "searched_model.zip"))
        shutil.copyfile(folder / "searched_model.zip", run / "model.zip")
    result = {k: (int(v) if k in ("env_steps", "generation") else float(v)) for k, v in res.items() if k != "final_layer"}
    result["start_from"] = start_from
    if gate is not None:  # the gate stays only with a layer found behind it; else the run's model acts alone
        result["gated"] = res["generation"] > 0
        if not result["gated"]:
            _drop_gate(run, cfg)
            log("no layer was kept behind the contact gate: the run's model acts without it")
    np.save(folder / "final_layer.npy", res["final_layer"])
    (folder / "result.json").write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    return result


def _drop_gate(run: Path, cfg: dict) -> None:
    """Take the contact gate out of a run: its ``contact_gate`` config section and its start's file."""
    import yaml

    out = {k: v for k, v in cfg.items() if k != "contact_gate"}
    tmp = run / "config.yaml.tmp"
    tmp.write_text(yaml.safe_dump(out, sort_keys=False), encoding="utf-8")
    tmp.replace(run / "config.yaml")
    (run / GATE_START_FILE).unlink(missing_ok=True)


def _checked_run(run: Path, needs_model: bool) -> tuple:
    """A run folder's config and its ``policy_search`` settings; a ConfigError names a missing
    ``config.yaml`` (or, with ``needs_model``, ``model.zip``: a search stopped part-way has its
    ``search/start_model.zip``) or a config without the section."""
    from agents.agent import load_config

    for name in ("config.yaml",) + (("model.zip",) if needs_model else ()):
        if not (run / name).is_file() and not (name == "model.zip" and (run / "search" / "start_model.zip").is_file()):
            raise ConfigError(f"{run}: no {name} (a run folder of agents.training.train, or a shipped agent's)")
    cfg = load_config(run / "config.yaml")
    settings = search_settings(cfg)
    if settings is None:
        raise ConfigError(f"{run / 'config.yaml'}: no policy_search section (add e.g. policy_search: {{generations: 30}})")
    if settings["reference"] == "start" and not (run / "distill" / "distilled.zip").is_file():
        raise ConfigError(f"{run}: policy_search.reference = 'start' needs the configuration's start, "
                          f"distill/distilled.zip (a distilled run)")
    if settings["gated"] and not (run / "distill" / "distilled.zip").is_file():  # search_settings checked the section
        raise ConfigError(f"{run}: policy_search.gated = true needs a contact_gate section in the config and the "
                          f"configuration's start, distill/distilled.zip (a distilled run)")
    return cfg, settings


def main(argv=None) -> None:
    """``python -m agents.training.policy_search RUN ...``: every run is checked before any is
    searched; a bad one is one error line naming it, exit code 2."""
    p = argparse.ArgumentParser(prog="python -m agents.training.policy_search", description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="run folders whose config has a policy_search section")
    args = p.parse_args(argv)
    for run in args.runs:
        try:
            _checked_run(run, needs_model=False)
        except ConfigError as exc:
            p.exit(2, f"{p.prog}: error: {exc}\n")
    import torch

    torch.set_num_threads(1)
    for run in args.runs:
        res = search_run(run, log=lambda s, r=run: print(f"{r.name}: {s}", flush=True))
        print(f"{run.name}: validation {res['start']:.5f} -> {res['best']:.5f} (generation {res['generation']})", flush=True)


if __name__ == "__main__":
    main()
