"""Fine-tuning by CMA-ES on the output layer (agents.training.policy_search).

Ground truth: the policy's own deterministic episodes (``model.predict`` on the validation env,
the evaluation's path) for the population's costs; for the search, a start damaged by a known
bias that the search must undo, re-validated independently from the saved ``model.zip``.
"""

import shutil

import numpy as np
import pytest
import yaml

from agents.agent import load_agent, load_config, make_native_vec_env
from agents.training import policy_search as ps
from agents.training.validation import make_validation_env, validation_costs, validation_seeds
from sc_gym import ConfigError

SHIPPED = "agents/pretrained/ppo_position_distill_seed0"
TAU_END = 40.0  # short episodes: 400 steps of 0.1 tau


def short(cfg: dict, impact) -> dict:
    return {**cfg, "env_kwargs": {**cfg["env_kwargs"], "impact": impact, "tau_end": TAU_END}}


def copy_of_shipped(tmp_path):
    """A run folder made of the shipped agent, without its search (a run before it)."""
    run = tmp_path / "run"
    shutil.copytree(SHIPPED, run, ignore=shutil.ignore_patterns("search"))
    return run


def test_settings_defaults_and_bad_fields():
    cfg = load_config("configs/agents/ppo_position_distill.yaml")
    assert ps.search_settings({**cfg, "policy_search": None}) is None
    assert ps.search_settings({**cfg, "policy_search": {}}) == ps.SEARCH_DEFAULTS
    for section, words in [({"generation": 3}, "'generation'"), ({"sigma": 0.0}, "policy_search.sigma = 0.0"),
                           ({"sigma": "1e-3"}, "policy_search.sigma = '1e-3'"),
                           ({"episodes": 0}, "policy_search.episodes = 0"),
                           ({"popsize": 1}, "policy_search.popsize = 1"),
                           ({"generations": True}, "policy_search.generations = True"), ([3], "must be a mapping")]:
        with pytest.raises(ConfigError, match=words.replace(".", r"\.").replace("[", r"\[")):
            ps.search_settings({**cfg, "policy_search": section})
    with pytest.raises(ConfigError, match="needs algo: ppo"):
        ps.search_settings({**cfg, "algo": "sac", "policy_search": {}})
    assert ps.impact_groups(cfg) == ("none", "gmb", "cfm", "cfm_emc")  # impact: random, scored model by model
    assert ps.impact_groups(short(cfg, "cfm")) == ("cfm",)


def test_output_layer_round_trip_and_shape():
    model = load_agent(SHIPPED).model
    w = ps.output_layer(model)
    assert w.shape == (129,)  # 128 weights and a bias
    ps.set_output_layer(model, w + 1.0)
    np.testing.assert_allclose(ps.output_layer(model), w + 1.0, rtol=1e-6)
    with pytest.raises(ValueError, match="128 numbers, the policy's has 129"):
        ps.set_output_layer(model, w[:128])


def test_population_costs_are_the_policys_own_episodes():
    """Each layer's costs on the population's vector env equal the episodes of ``model.predict`` with
    that layer written in, on the validation env (the evaluation's path), seed by seed."""
    agent = load_agent(SHIPPED)
    cfg, model = short(agent.config, "cfm"), agent.model
    w0 = ps.output_layer(model)
    layers = [w0, w0 + np.r_[np.zeros(128), 0.02]]  # the start and a bias shifted by 0.02 (0.07 A)
    seeds = [11, 12, 13]
    venv = make_native_vec_env(cfg, len(layers) * len(seeds))
    costs, steps = ps.population_costs(model, venv, agent.obs_normalizer, layers, seeds)
    assert costs.shape == (2, 3) and steps == 2 * 3 * int(TAU_END / 0.1)
    val_env = make_validation_env(cfg, len(seeds))
    for layer, row in zip(layers, costs):
        ps.set_output_layer(model, layer)
        np.testing.assert_allclose(row, validation_costs(model, val_env, seeds, agent.obs_normalizer), rtol=1e-5)
    assert (costs[1] > costs[0]).all()  # the shifted bias costs on every plant
    with pytest.raises(ValueError, match="6 sub-envs for 3 layers x 3 seeds"):
        ps.population_costs(model, venv, agent.obs_normalizer, layers + [w0], seeds)


def test_worst_relative_change_ranks_by_the_worst_group():
    ref = np.array([[2.0, 2.0]])
    costs = {"a": np.vstack([[1.0, 1.0], [1.9, 1.9], ref]),  # layer 0 gains 50 % on a, loses 10 % on b
             "b": np.vstack([[4.4, 4.4], [3.8, 3.8], 2 * ref])}  # layer 1 gains 5 % on both
    np.testing.assert_allclose(ps.worst_relative_change(costs, reference=2), [0.1, -0.05, 0.0])


def test_search_undoes_a_damaged_bias(tmp_path):
    """A run whose model's bias is shifted by 0.03 (0.1 A of current offset): the search keeps a
    layer that validates below it and wins back at least half of what the damage cost against the
    undamaged model; the kept layer is model.zip (re-validated from disk), the model before it is
    kept, and a second call leaves the run as it is."""
    run = copy_of_shipped(tmp_path)
    cfg = short(load_config(run / "config.yaml"), ["none", "cfm"])
    cfg.update(seed=0, eval={"freq": 1, "episodes": 4},
               policy_search={"generations": 6, "episodes": 2, "sigma": 2e-3, "popsize": 8, "validate_every": 3})
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    agent = load_agent(run)
    val_env = make_validation_env(cfg, 4)
    undamaged = np.mean(validation_costs(agent.model, val_env, validation_seeds(cfg), agent.obs_normalizer))
    w0 = ps.output_layer(agent.model)
    ps.set_output_layer(agent.model, w0 + np.r_[np.zeros(128), 0.03])
    agent.model.save(str(run / "model.zip"))
    damaged = (run / "model.zip").read_bytes()

    res = ps.search_run(run, log=lambda s: None)
    assert (run / "search" / "start_model.zip").read_bytes() == damaged
    assert res["generation"] > 0 and res["start"] > undamaged + 0.01  # the damage costs
    assert res["best"] < res["start"] - 0.5 * (res["start"] - undamaged)
    again = load_agent(run)
    cost = np.mean(validation_costs(again.model, val_env, validation_seeds(cfg), again.obs_normalizer))
    assert cost == pytest.approx(res["best"], rel=1e-9)
    gens = np.genfromtxt(run / "search" / "generations.csv", delimiter=",", names=True)
    assert len(gens) == 6 and list(gens.dtype.names[-2:]) == ["mean_change_none", "mean_change_cfm"]
    curve = np.genfromtxt(run / "search" / "validation" / "costs.csv", delimiter=",", names=True)
    assert len(curve) == 3 and curve["mean_cost"][0] == pytest.approx(res["start"])  # start, generations 3 and 6
    before = (run / "model.zip").read_bytes()
    assert ps.search_run(run, log=lambda s: None) == res and (run / "model.zip").read_bytes() == before
    from agents.training.ship import ship_run

    shipped = ship_run(run, tmp_path / "shipped")[0]  # the agent brings the search's curve
    assert (shipped / "search" / "validation" / "costs.csv").read_bytes() == (
        run / "search" / "validation" / "costs.csv").read_bytes()
    assert (shipped / "model.zip").read_bytes() == before


def test_search_run_needs_a_section(tmp_path):
    run = copy_of_shipped(tmp_path)
    cfg = load_config(run / "config.yaml")
    cfg.pop("policy_search")
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    with pytest.raises(ConfigError, match="no policy_search section"):
        ps.search_run(run)


def test_train_refuses_a_bad_section_before_any_run_folder(tmp_path):
    from agents.training.train import train

    cfg = load_config("configs/agents/ppo_position_distill.yaml")
    cfg["policy_search"] = {"sigma": -1.0}
    with pytest.raises(ConfigError, match=r"policy_search\.sigma = -1\.0: must be a number > 0"):
        train(cfg, 0, tmp_path, progress=False)
    assert not any(tmp_path.iterdir())


def test_the_command_refuses_a_bad_run_in_one_line_and_touches_nothing(tmp_path, capsys):
    good = copy_of_shipped(tmp_path)
    before = (good / "model.zip").read_bytes()
    for bad, words in [(tmp_path / "absent", "absent: no config.yaml"),
                       (tmp_path / "run" / "validation", "validation: no config.yaml")]:
        with pytest.raises(SystemExit) as exc:
            ps.main([str(good), str(bad)])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert words in err and len(err.strip().splitlines()) == 1
    assert (good / "model.zip").read_bytes() == before and not (good / "search").exists()
    with pytest.raises(ConfigError, match="no model.zip"):
        (good / "model.zip").unlink()
        ps.search_run(good)
