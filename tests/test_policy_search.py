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
                           ({"generations": True}, "policy_search.generations = True"),
                           ({"nominal": "yes"}, "policy_search.nominal = 'yes': must be true or false"),
                           ({"tail": 0.0}, "policy_search.tail = 0.0: must be a fraction"),
                           ({"tail": 1.5}, "policy_search.tail = 1.5"),
                           ({"reference": "best"}, "policy_search.reference = 'best': must be one of"),
                           ({"parameters": "all"}, "policy_search.parameters = 'all': must be one of"),
                           ([3], "must be a mapping")]:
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


def test_tail_ranks_a_regime_switch_on_one_plant_behind_a_small_gain_on_each():
    """Four plants: layer 0 gains 10 % on three and loses 20 % on one (its mean cost falls by 2.5 %);
    layer 1 gains 1 % on each.  The mean ranks layer 0 first; the worst half (tail 0.5, the mean of
    the two largest per-plant changes, (-0.1 + 0.2) / 2) ranks layer 1 first."""
    ref = np.array([[2.0, 2.0, 2.0, 2.0]])
    costs = {"a": np.vstack([[1.8, 1.8, 1.8, 2.4], [1.98, 1.98, 1.98, 1.98], ref])}
    np.testing.assert_allclose(ps.worst_relative_change(costs, reference=2), [-0.025, -0.01, 0.0])
    np.testing.assert_allclose(ps.worst_relative_change(costs, reference=2, tail=0.5), [0.05, -0.01, 0.0])
    np.testing.assert_allclose(ps.worst_relative_change(costs, reference=2, tail=0.25), [0.2, -0.01, 0.0])
    np.testing.assert_allclose(ps.worst_relative_change(costs, reference=2, tail=1.0), [-0.025, -0.01, 0.0])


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


def nominal_search_run(tmp_path):
    """The damaged-bias run of the test above, searched with the nominal rig in its groups."""
    run = copy_of_shipped(tmp_path)
    cfg = short(load_config(run / "config.yaml"), ["none", "cfm"])
    cfg.update(seed=0, eval={"freq": 1, "episodes": 4},
               policy_search={"generations": 4, "episodes": 2, "sigma": 2e-3, "popsize": 8, "validate_every": 2,
                              "nominal": True})
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    agent = load_agent(run)
    ps.set_output_layer(agent.model, ps.output_layer(agent.model) + np.r_[np.zeros(128), 0.03])
    agent.model.save(str(run / "model.zip"))
    return run, cfg


def rig_costs(run, cfg) -> dict:
    """The nominal episode's cost of the run's model.zip under each impact model, by model.predict."""
    agent = load_agent(run)
    out = {}
    for imp in cfg["env_kwargs"]["impact"]:
        env = make_native_vec_env(cfg, 1, impact=imp, randomize=False)
        out[imp] = validation_costs(agent.model, env, [0], agent.obs_normalizer)[0]
        env.close()
    return out


def test_nominal_groups_score_and_guard_the_rig(tmp_path):
    """With ``nominal: true`` the generations carry a nominal group per impact model; nominal.csv's
    first row is the start's own rig episodes (model.predict, any seed: the rig is deterministic)
    and the kept model.zip costs no more than the start on the rig under any impact model."""
    run, cfg = nominal_search_run(tmp_path)
    start = rig_costs(run, cfg)
    res = ps.search_run(run, log=lambda s: None)
    gens = np.genfromtxt(run / "search" / "generations.csv", delimiter=",", names=True)
    assert list(gens.dtype.names[-4:]) == ["mean_change_none", "mean_change_cfm", "mean_change_none_nominal",
                                           "mean_change_cfm_nominal"]
    rows = np.genfromtxt(run / "search" / "validation" / "nominal.csv", delimiter=",", names=True)
    assert len(rows) == 3 and rows["keepable"][0] == 1  # the start, generations 2 and 4
    for imp in ("none", "cfm"):
        assert rows[f"nominal_{imp}"][0] == pytest.approx(start[imp], rel=1e-5)
    kept = rig_costs(run, cfg)
    assert res["generation"] > 0 and all(kept[imp] <= start[imp] * (1 + 1e-6) for imp in start)
    from agents.training.ship import ship_run

    shipped = ship_run(run, tmp_path / "shipped")[0]  # the agent brings the rig's curve
    assert (shipped / "search" / "validation" / "nominal.csv").read_bytes() == (
        run / "search" / "validation" / "nominal.csv").read_bytes()


def test_nominal_guard_keeps_the_start_when_every_layer_loses_on_the_rig(tmp_path, monkeypatch):
    """A rig on which every layer but the start's costs 1 more: no searched layer may be kept, so
    the run keeps its start (model.zip unchanged), however much better they validate."""
    run, cfg = nominal_search_run(tmp_path)
    damaged = (run / "model.zip").read_bytes()
    w0 = ps.output_layer(load_agent(run).model)
    real = ps.population_costs

    def rig_punished(model, venv, normalizer, layers, seeds, parameters="output", gate=None):
        costs, steps = real(model, venv, normalizer, layers, seeds, parameters, gate)
        if venv.num_envs == 1:  # the validation's rig episodes
            costs = costs + (0.0 if np.array_equal(np.atleast_2d(layers)[0], w0) else 1.0)
        return costs, steps

    monkeypatch.setattr(ps, "population_costs", rig_punished)
    res = ps.search_run(run, log=lambda s: None)
    rows = np.genfromtxt(run / "search" / "validation" / "nominal.csv", delimiter=",", names=True)
    assert list(rows["keepable"]) == [1, 0, 0]
    assert res["generation"] == 0 and (run / "model.zip").read_bytes() == damaged
    curve = np.genfromtxt(run / "search" / "validation" / "costs.csv", delimiter=",", names=True)
    assert curve["mean_cost"][1:].min() < curve["mean_cost"][0]  # the searched layers did validate better


def test_nominal_search_starts_from_the_distilled_policy_that_the_model_lost_to(tmp_path):
    """A run whose model.zip (PPO's checkpoint) is the damaged layer and whose distilled policy is
    the undamaged one: the search starts from the distilled policy, and the kept model.zip costs
    no more than it on the rig under any impact model."""
    run, cfg = nominal_search_run(tmp_path)
    damaged = (run / "model.zip").read_bytes()
    (run / "distill").mkdir(exist_ok=True)
    shutil.copyfile(SHIPPED + "/model.zip", run / "distill" / "distilled.zip")
    undamaged = tmp_path / "undamaged"  # the distilled policy as an agent folder of the run's config
    shutil.copytree(SHIPPED, undamaged, ignore=shutil.ignore_patterns("search"))
    shutil.copyfile(run / "config.yaml", undamaged / "config.yaml")
    reference = rig_costs(undamaged, cfg)
    assert all(v < rig_costs(run, cfg)[k] for k, v in reference.items())  # the damage costs on the rig
    res = ps.search_run(run, log=lambda s: None)
    assert res["start_from"] == "distilled" and (run / "model.zip").read_bytes() != damaged
    assert (run / "search" / "start_model.zip").read_bytes() == damaged  # the model before the search is kept
    kept = rig_costs(run, cfg)
    assert all(kept[imp] <= reference[imp] * (1 + 1e-6) for imp in reference)


def test_reference_start_ranks_against_the_start_and_keeps_the_models_path(tmp_path):
    """``reference: start`` with a distilled policy that equals the model scores every generation
    exactly as the default reference (the same rows: the same CMA-ES path, with the start's
    episodes counted in the env steps); with the damaged model
    and the undamaged distilled policy the search starts from the model (not the distilled policy,
    although the model costs more on the rig), and its candidates score against the distilled policy:
    positive at first (the damage is not undone in one step), where the default reference (the
    damaged model against itself, no distilled policy) scores its best candidate below zero."""
    def search(reference, distilled, name):
        run, cfg = nominal_search_run(tmp_path / name)
        cfg["policy_search"].update(reference=reference, generations=2)
        (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
        if distilled is not False:
            (run / "distill").mkdir(exist_ok=True)
            shutil.copyfile(distilled or run / "model.zip", run / "distill" / "distilled.zip")
        res = ps.search_run(run, log=lambda s: None)
        return res, np.genfromtxt(run / "search" / "generations.csv", delimiter=",", names=True), run

    _, same_default, _ = search("search", None, "a")
    _, same_start, _ = search("start", None, "b")
    np.testing.assert_array_equal(same_start["sigma"], same_default["sigma"])  # the same ranking, the same step
    for name in same_default.dtype.names[3:]:  # the start's row runs in its own float32 batch: 1e-7 of a change
        np.testing.assert_allclose(same_start[name], same_default[name], rtol=0, atol=1e-7, err_msg=name)
    assert (same_start["env_steps"] > same_default["env_steps"]).all()
    res, gens, run = search("start", SHIPPED + "/model.zip", "c")
    _, centred, _ = search("search", False, "d")  # the damaged model, against itself
    assert res["start_from"] == "model"
    assert (run / "search" / "start_model.zip").read_bytes() != (run / "distill" / "distilled.zip").read_bytes()
    assert gens["best_score"][0] > 0 > centred["best_score"][0]


def test_reference_start_needs_a_distilled_policy(tmp_path):
    run, cfg = nominal_search_run(tmp_path)
    cfg["policy_search"]["reference"] = "start"
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    with pytest.raises(ConfigError, match="reference = 'start' needs the configuration's start, distill/distilled.zip"):
        ps.search_run(run)
    assert not (run / "search").exists()


def test_reference_start_keeps_the_model_when_no_layer_passes_the_rig(tmp_path, monkeypatch):
    """Searching a damaged model against its undamaged distilled start, with a rig on which every
    searched layer costs 1 more: the damaged start costs more on the rig than the distilled policy,
    so no validated layer is keepable; the run keeps its model (model.zip unchanged) and reports
    the start's validation cost as the kept one."""
    run, cfg = nominal_search_run(tmp_path)
    cfg["policy_search"].update(reference="start", generations=2)
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    (run / "distill").mkdir(exist_ok=True)
    shutil.copyfile(SHIPPED + "/model.zip", run / "distill" / "distilled.zip")
    damaged = (run / "model.zip").read_bytes()
    unpunished = [ps.output_layer(load_agent(run).model), ps.output_layer(load_agent(SHIPPED).model)]
    real = ps.population_costs

    def rig_punished(model, venv, normalizer, layers, seeds, parameters="output", gate=None):  # the start's and the distilled policy's layers cost as they do
        costs, steps = real(model, venv, normalizer, layers, seeds, parameters, gate)
        if venv.num_envs == 1 and not any(np.array_equal(np.atleast_2d(layers)[0], w) for w in unpunished):
            costs = costs + 1.0
        return costs, steps

    monkeypatch.setattr(ps, "population_costs", rig_punished)
    res = ps.search_run(run, log=lambda s: None)
    rows = np.genfromtxt(run / "search" / "validation" / "nominal.csv", delimiter=",", names=True)
    assert list(rows["keepable"]) == [0, 0]  # the start, generation 2
    assert res["generation"] == 0 and res["best"] == res["start"] and (run / "model.zip").read_bytes() == damaged


def test_output_and_bias_costs_are_the_policys_own_episodes():
    """``parameters: output+bias`` (257 numbers: the output layer, then the last hidden layer's
    bias): each row's costs equal ``model.predict``'s episodes with those numbers written in."""
    agent = load_agent(SHIPPED)
    cfg, model = short(agent.config, "cfm"), agent.model
    w0 = ps.output_layer(model, "output+bias")
    assert w0.shape == (257,) and np.array_equal(w0[:129], ps.output_layer(model))
    shift = np.zeros(257)
    shift[129:] = 0.05 * np.cos(np.arange(128))  # every hidden unit's bias moved
    layers = [w0, w0 + shift]
    seeds = [11, 12]
    venv = make_native_vec_env(cfg, len(layers) * len(seeds))
    costs, _ = ps.population_costs(model, venv, agent.obs_normalizer, layers, seeds, "output+bias")
    val_env = make_validation_env(cfg, len(seeds))
    for layer, row in zip(layers, costs):
        ps.set_output_layer(model, layer, "output+bias")
        np.testing.assert_allclose(row, validation_costs(model, val_env, seeds, agent.obs_normalizer), rtol=1e-5)
    assert not np.allclose(costs[0], costs[1])  # the shift changes the episodes
    ps.set_output_layer(model, w0, "output+bias")
    with pytest.raises(ValueError, match="129 numbers, the policy's has 257"):
        ps.set_output_layer(model, w0[:129], "output+bias")
    with pytest.raises(ValueError, match="layers of 257 numbers, the output layer has 129"):
        ps.population_costs(model, venv, agent.obs_normalizer, layers, seeds)


def test_output_and_bias_search_undoes_a_damaged_bias_and_moves_the_hidden_bias(tmp_path):
    """The damaged-bias run (output bias shifted by 0.03) searched with ``parameters: output+bias``:
    the kept model validates below the damaged start, its last hidden bias has moved with the
    output layer, and model.zip re-validated from disk costs what the search reported."""
    run = copy_of_shipped(tmp_path)
    cfg = short(load_config(run / "config.yaml"), ["none", "cfm"])
    cfg.update(seed=0, eval={"freq": 1, "episodes": 4},
               policy_search={"generations": 6, "episodes": 2, "sigma": 2e-3, "popsize": 8, "validate_every": 3,
                              "parameters": "output+bias"})
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    agent = load_agent(run)
    w0 = ps.output_layer(agent.model, "output+bias")
    ps.set_output_layer(agent.model, w0 + np.r_[np.zeros(128), 0.03, np.zeros(128)], "output+bias")
    agent.model.save(str(run / "model.zip"))

    res = ps.search_run(run, log=lambda s: None)
    assert res["generation"] > 0 and res["best"] < res["start"]
    again = load_agent(run)
    kept = ps.output_layer(again.model, "output+bias")
    assert np.abs(kept[129:] - w0[129:]).max() > 1e-4  # the hidden bias was searched too
    val_env = make_validation_env(cfg, 4)
    cost = np.mean(validation_costs(again.model, val_env, validation_seeds(cfg), again.obs_normalizer))
    assert cost == pytest.approx(res["best"], rel=1e-9)


def test_impacts_narrow_the_scores_the_rig_guard_and_the_validation(tmp_path):
    """``impacts: [cfm]`` on a config of none and cfm: the generations and the rig guard carry cfm
    only, and the search's validation costs are the policy's own episodes on the validation env
    with cfm alone (not on the config's mix); the run's config is left as it was."""
    run, cfg = nominal_search_run(tmp_path)
    cfg["policy_search"] = {**cfg["policy_search"], "generations": 2, "validate_every": 2, "impacts": ["cfm"]}
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    narrowed = ps.searched_config(cfg, ps.search_settings(cfg))
    assert narrowed["env_kwargs"]["impact"] == ["cfm"] and ps.impact_groups(narrowed) == ("cfm",)
    start = load_agent(run)
    seeds = validation_seeds(cfg)
    own = {}
    for label, c in (("cfm", narrowed), ("mix", cfg)):
        env = make_validation_env(c, len(seeds))
        own[label] = np.mean(validation_costs(start.model, env, seeds, start.obs_normalizer))
        env.close()
    res = ps.search_run(run, log=lambda s: None)
    gens = np.genfromtxt(run / "search" / "generations.csv", delimiter=",", names=True)
    assert [n for n in gens.dtype.names if n.startswith("mean_change")] == ["mean_change_cfm", "mean_change_cfm_nominal"]
    rows = np.genfromtxt(run / "search" / "validation" / "nominal.csv", delimiter=",", names=True)
    assert [n for n in rows.dtype.names if n.startswith("nominal_")] == ["nominal_cfm"]
    assert res["start"] == pytest.approx(own["cfm"], rel=1e-9) and own["cfm"] != pytest.approx(own["mix"], rel=1e-3)
    assert load_config(run / "config.yaml")["env_kwargs"]["impact"] == ["none", "cfm"]
    with pytest.raises(ConfigError, match=r"policy_search\.impacts = \['gmb'\]: must be a list of distinct impact "
                                          r"models of the config's env \(\['none', 'cfm'\]\)"):
        ps.search_settings({**cfg, "policy_search": {"impacts": ["gmb"]}})
    for bad in ("cfm", [], ["cfm", "cfm"], [1]):
        with pytest.raises(ConfigError, match="policy_search.impacts = "):
            ps.search_settings({**cfg, "policy_search": {"impacts": bad}})
