"""The contact gate (agents.contact_gate; docs/agents.md, "The contact gate").

Ground truth: the window in metres against the observation's tanh-scaled gap feature (analytic);
the gated agent's episodes against its two policies' own (a window that never opens is the
policy, one that never closes is the start, step by step the action is the one the window names);
the search's population behind the gate against the gated agent's episodes on the validation env.
"""

import math
import shutil

import numpy as np
import pytest
import yaml

from agents.agent import contact_gate_of, load_agent, load_config, make_native_vec_env
from agents.contact_gate import START_FILE, ContactGate, GatedModel, gate_settings
from agents.evaluation.rollout import vector_rollout
from agents.training import policy_search as ps
from agents.training.validation import make_validation_env, validation_costs, validation_seeds
from sc_gym import ConfigError

SHIPPED = "agents/pretrained/ppo_speed_switch_seed0/p_present"  # the shipped ppo_speed_distill seed 0, with P
START = "agents/pretrained/ppo_speed_switch_start_seed0/p_present"


def gated_folder(tmp_path, distance_m=0.05, penetration_m=0.005, impact="cfm", name="gated"):
    """The shipped speed agent with its distilled start behind a contact gate."""
    run = tmp_path / name
    shutil.copytree(SHIPPED, run, ignore=shutil.ignore_patterns("search"))
    cfg = load_config(run / "config.yaml")
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "impact": impact}  # the full episode: B meets P at step 172 of 1000
    cfg["contact_gate"] = {"distance_m": distance_m, "penetration_m": penetration_m}
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    (run / "contact_gate").mkdir()
    shutil.copyfile(START + "/model.zip", run / START_FILE)
    return run


def test_window_in_metres_on_the_gap_feature():
    gate = ContactGate(index=1, scale_m=0.05, distance_m=0.03, penetration_m=0.005)
    gaps = np.array([-0.2, -0.0051, -0.0049, 0.0, 0.0299, 0.0301, 0.5])  # m; -0.2: B past a P that is not there
    obs = np.zeros((len(gaps), 3), np.float32)
    obs[:, 1] = np.tanh(gaps / 0.05)
    np.testing.assert_array_equal(gate.near(obs), [False, False, True, True, True, False, False])
    assert gate.near(obs[3]) and not gate.near(obs[0])  # a single observation
    assert gate.hi == pytest.approx(math.tanh(0.6)) and gate.lo == pytest.approx(math.tanh(-0.1))


def test_settings_and_bad_fields():
    cfg = load_config("configs/agents/ppo_speed_distill.yaml")
    assert gate_settings(cfg) is None
    assert gate_settings({**cfg, "contact_gate": {"distance_m": 0.05}}) == {"distance_m": 0.05, "penetration_m": 0.005}
    for section, words in [({}, "contact_gate.distance_m = None: must be a distance in metres > 0"),
                           ({"distance_m": -0.01}, "contact_gate.distance_m = -0.01"),
                           ({"distance_m": True}, "contact_gate.distance_m = True"),
                           ({"distance_m": "5cm"}, "contact_gate.distance_m = '5cm'"),
                           ({"distance_m": float("nan")}, "contact_gate.distance_m = nan"),
                           ({"distance_m": 0.05, "penetration_m": 0}, "contact_gate.penetration_m = 0"),
                           ({"distance": 0.05}, r"field\(s\) \['distance'\] unknown"),
                           ([0.05], "must be a mapping")]:
        with pytest.raises(ConfigError, match=words.replace("[0", r"\[0")):
            gate_settings({**cfg, "contact_gate": section})
    with pytest.raises(ConfigError, match="contact_gate is for the speed task"):
        gate_settings({**cfg, "task": "position", "contact_gate": {"distance_m": 0.05}})


def test_gate_reads_the_envs_gap_feature():
    cfg = load_config("configs/agents/ppo_speed_distill.yaml")
    gate = contact_gate_of({**cfg, "contact_gate": {"distance_m": 0.05}})
    assert contact_gate_of(cfg) is None
    assert load_agent(SHIPPED).make_env().unwrapped.observation_names[gate.index] == "gap"
    assert gate.hi == pytest.approx(math.tanh(0.05 / 0.05))  # configs/env.yaml: the gap's scale is 0.05 m


def episode(policy, cfg, impact="cfm"):
    env = make_native_vec_env(cfg, 1, impact=impact, randomize=False)
    try:
        return vector_rollout(env, policy, [0])[0]
    finally:
        env.close()


def test_gated_agent_is_its_start_inside_the_window_and_its_policy_outside(tmp_path):
    policy, start = load_agent(SHIPPED), load_agent(START)
    agent = load_agent(gated_folder(tmp_path))
    cfg = agent.config
    never = load_agent(gated_folder(tmp_path, 1e-9, 1e-9, name="never"))  # the window never opens
    always = load_agent(gated_folder(tmp_path, name="always"))
    always.gated.gate.lo, always.gated.gate.hi = -2.0, 2.0  # a window around every feature value: it never closes
    assert episode(never.predict, cfg).ret == episode(policy.predict, cfg).ret
    assert episode(always.predict, cfg).ret == episode(start.predict, cfg).ret
    seen = []

    def recorded(obs):
        a = agent.predict(obs)
        seen.append((agent.gated.gate.near(obs)[0], a[0, 0], policy.predict(obs)[0, 0], start.predict(obs)[0, 0]))
        return a

    ep = episode(recorded, cfg)
    near = np.array([s[0] for s in seen])
    acts = np.array([s[1:] for s in seen])
    assert 3 <= near.sum() < len(near) / 4  # the approach and the contact, not the episode
    np.testing.assert_array_equal(acts[near, 0], acts[near, 2])
    np.testing.assert_array_equal(acts[~near, 0], acts[~near, 1])
    assert np.abs(acts[near, 1] - acts[near, 2]).max() > 1e-4  # the two policies differ there
    assert ep.ret not in (episode(policy.predict, cfg).ret, episode(start.predict, cfg).ret)


def test_a_gated_agent_without_its_start_is_refused_by_name(tmp_path):
    run = gated_folder(tmp_path)
    (run / START_FILE).write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match=r"contact_gate/start\.zip: not a zip archive"):
        load_agent(run)
    (run / START_FILE).unlink()
    with pytest.raises(ConfigError, match=r"contact_gate section but contact_gate/start\.zip .* is missing"):
        load_agent(run)


def test_population_behind_the_gate_is_the_gated_agents_own_episodes(tmp_path):
    """Each layer's costs behind the gate on the population's vector env equal the gated agent's
    episodes (GatedModel.predict on the validation env) with that layer written in."""
    agent = load_agent(gated_folder(tmp_path))
    cfg, model = agent.config, agent.model
    w0 = ps.output_layer(model)
    layers = [w0, w0 + np.r_[np.zeros(128), 0.02]]
    seeds = [21, 22, 23]
    gate = (agent.gated.gate, agent.gated.start_model)
    venv = make_native_vec_env(cfg, len(layers) * len(seeds))
    costs, _ = ps.population_costs(model, venv, agent.obs_normalizer, layers, seeds, gate=gate)
    ungated, _ = ps.population_costs(model, venv, agent.obs_normalizer, layers, seeds)
    venv.close()
    val_env = make_validation_env(cfg, len(seeds))
    for layer, row in zip(layers, costs):
        ps.set_output_layer(model, layer)
        gated = GatedModel(model, gate[1], gate[0], agent.obs_normalizer)
        np.testing.assert_allclose(row, validation_costs(gated, val_env, seeds), rtol=1e-5)
    assert np.abs(costs - ungated).max() > 1e-4  # the gate changed the episodes


def gated_search_run(tmp_path, nominal: bool, damage: float = 0.0):
    """A run of the shipped speed agent (its output bias shifted by ``damage``), its distilled
    start, and a short gated search (with the rig guard if ``nominal``)."""
    run = gated_folder(tmp_path, impact=["none", "cfm"], name="run")
    if damage:
        model = load_agent(run).model
        ps.set_output_layer(model, ps.output_layer(model) + np.r_[np.zeros(128), damage])
        model.save(str(run / "model.zip"))
    (run / START_FILE).unlink()  # a run before its search: the search puts the start there
    (run / "distill").mkdir(exist_ok=True)
    shutil.copyfile(START + "/model.zip", run / "distill" / "distilled.zip")
    shutil.copyfile(START + "/obs_normalizer.npz", run / "distill" / "obs_normalizer.npz")  # a distilled run's
    cfg = load_config(run / "config.yaml")
    cfg.update(seed=0, eval={"freq": 1, "episodes": 4},
               policy_search={"generations": 2, "episodes": 2, "sigma": 2e-3, "popsize": 6, "validate_every": 2,
                              "nominal": nominal, "gated": True})
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    return run, cfg


def test_gated_search_keeps_its_layer_behind_the_gate(tmp_path):
    """A damaged bias searched behind the gate: the kept layer validates below the damaged start,
    the run is a gated agent, and re-validated from disk behind its gate it costs what the search
    reported."""
    run, cfg = gated_search_run(tmp_path, nominal=False, damage=0.03)
    res = ps.search_run(run, log=lambda s: None)
    assert res["generation"] > 0 and res["best"] < res["start"] and res["gated"] is True
    agent = load_agent(run)
    assert agent.gated is not None and (run / START_FILE).read_bytes() == (run / "distill" / "distilled.zip").read_bytes()
    val_env = make_validation_env(cfg, 4)
    cost = np.mean(validation_costs(agent.gated, val_env, validation_seeds(cfg)))
    assert cost == pytest.approx(res["best"], rel=1e-9)
    from agents.training.ship import ship_run

    folders = ship_run(run, tmp_path / "shipped")
    shipped = load_agent(folders[0])  # the shipped agent brings its gate's start
    assert np.mean(validation_costs(shipped.gated, val_env, validation_seeds(cfg))) == pytest.approx(cost, rel=1e-12)
    start = load_agent(folders[1])  # and its start, an agent of its own that acts alone
    assert start.gated is None and "contact_gate" not in start.config and "policy_search" not in start.config


def test_gated_search_that_keeps_no_layer_drops_the_gate(tmp_path, monkeypatch):
    """A rig on which every searched layer costs 1 more: generation 0 is kept, so the run's model
    acts without the gate: no contact_gate section, no start file, model.zip unchanged."""
    run, cfg = gated_search_run(tmp_path, nominal=True)
    before = (run / "model.zip").read_bytes()
    w0 = ps.output_layer(load_agent(SHIPPED).model)
    real = ps.population_costs

    def rig_punished(model, venv, normalizer, layers, seeds, parameters="output", gate=None):
        costs, steps = real(model, venv, normalizer, layers, seeds, parameters, gate)
        if venv.num_envs == 1 and not np.array_equal(np.atleast_2d(layers)[0], w0):
            costs = costs + 1.0
        return costs, steps

    monkeypatch.setattr(ps, "population_costs", rig_punished)
    res = ps.search_run(run, log=lambda s: None)
    assert res["generation"] == 0 and res["gated"] is False
    assert "contact_gate" not in load_config(run / "config.yaml") and not (run / START_FILE).exists()
    assert (run / "model.zip").read_bytes() == before and load_agent(run).gated is None


def test_gated_search_needs_the_gate_and_the_start(tmp_path):
    run, cfg = gated_search_run(tmp_path, nominal=False)
    (run / "distill" / "distilled.zip").unlink()
    with pytest.raises(ConfigError, match="gated = true needs a contact_gate section in the config and the "
                                          "configuration's start, distill/distilled.zip"):
        ps.search_run(run)
    assert not (run / "search").exists()
    with pytest.raises(ConfigError, match="gated = true needs a contact_gate section"):
        ps.search_settings({k: v for k, v in cfg.items() if k != "contact_gate"})
    from agents.training.train import _check_distill

    with pytest.raises(ConfigError, match="contact_gate is put in place by the gated policy search"):
        _check_distill({**cfg, "policy_search": {**cfg["policy_search"], "gated": False}})
