"""The scenario switch (agents.scenario_switch; docs/agents.md, "The scenario switch").

Ground truth: the switched agent's episodes against its two policies' own episodes, each run
alone on its own config's env (without P the agent's own policy, with P the inner agent on the
observation without the bit); a mixed batch against the two policies' actions row by row.
"""

import shutil

import numpy as np
import pytest
import yaml

from agents.agent import check_agent, load_agent, load_config, make_native_vec_env
from agents.evaluation.rollout import vector_rollout
from agents.scenario_switch import switch_settings
from agents.training.ship import main as ship_main, ship_switch
from sc_gym import ConfigError

SWITCHED = "agents/pretrained/ppo_speed_switch_seed0"
POSITION = "agents/pretrained/ppo_position_distill_seed{}"  # trained with the p_present bit


def alone(tmp_path, folder):
    """The switched agent's own policy alone: its folder without the section and the inner agent."""
    out = tmp_path / "alone"
    shutil.copytree(folder, out, ignore=shutil.ignore_patterns("p_present"))
    cfg = load_config(out / "config.yaml")
    del cfg["scenario_switch"]
    (out / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    return out


def costs(agent, impact, seeds):
    env = make_native_vec_env(agent.config, len(seeds), impact=impact)
    try:
        return [-ep.ret for ep in vector_rollout(env, agent.predict, seeds)]
    finally:
        env.close()


def test_switched_agent_is_its_own_policy_without_p_and_the_inner_agent_with_p(tmp_path):
    switched = load_agent(SWITCHED)
    own, inner = load_agent(alone(tmp_path, SWITCHED)), load_agent(f"{SWITCHED}/p_present")
    assert switched.config["observe_p_present"] and not inner.config.get("observe_p_present", False)
    seeds = [500000, 500001]
    np.testing.assert_array_equal(costs(switched, "none", seeds), costs(own, "none", seeds))
    np.testing.assert_array_equal(costs(switched, "cfm", seeds), costs(inner, "cfm", seeds))  # inner: its own env
    assert costs(own, "cfm", seeds) != costs(inner, "cfm", seeds)  # the two policies differ where P is


def test_mixed_batch_and_single_observation(tmp_path):
    switched = load_agent(SWITCHED)
    own, inner = load_agent(alone(tmp_path, SWITCHED)), load_agent(f"{SWITCHED}/p_present")
    env = make_native_vec_env(switched.config, 6, impact="random")
    try:
        obs, _ = env.reset(seed=list(range(500000, 500006)))
        has_p = obs[:, -1] > 0.5
        assert has_p.any() and (~has_p).any()  # the draws give both scenarios
        action = switched.predict(obs)
        np.testing.assert_array_equal(action[has_p], inner.predict(obs[has_p, :-1]))  # each policy on its rows
        np.testing.assert_array_equal(action[~has_p], own.predict(obs[~has_p]))
        for row in range(len(obs)):  # one observation at a time: the policy of that row's scenario
            expected = inner.predict(obs[row, :-1]) if has_p[row] else own.predict(obs[row])
            np.testing.assert_array_equal(switched.predict(obs[row]), expected)
    finally:
        env.close()


def test_inner_agent_that_sees_the_bit_gets_it(tmp_path):
    a, b = POSITION.format(0), POSITION.format(1)
    dest = ship_switch(a, b, tmp_path / "pos_switch_seed0")
    switched, first, second = load_agent(dest), load_agent(a), load_agent(b)
    assert switched.config["name"] == "pos_switch" and switched.config["scenario_switch"] == {"p_present": "p_present"}
    env = make_native_vec_env(switched.config, 6, impact="random")
    try:
        obs, _ = env.reset(seed=list(range(500000, 500006)))
    finally:
        env.close()
    has_p = obs[:, -1] > 0.5
    assert has_p.any() and (~has_p).any()
    action = switched.predict(obs)  # the inner agent observes the bit: it gets the whole observation
    np.testing.assert_array_equal(action[has_p], second.predict(obs[has_p]))
    np.testing.assert_array_equal(action[~has_p], first.predict(obs[~has_p]))


def test_start_keeps_start_of(tmp_path):
    a = "agents/pretrained/ppo_position_distill_start_seed0"
    dest = ship_switch(a, "agents/pretrained/ppo_position_distill_start_seed1", tmp_path / "pos_switch_start_seed0")
    cfg = load_config(dest / "config.yaml")
    assert cfg["name"] == "pos_switch_start" and cfg["start_of"] == "pos_switch"


def _section(tmp_path, section, observe=True, name="bad"):
    out = tmp_path / name
    shutil.copytree(POSITION.format(0), out)
    cfg = load_config(out / "config.yaml")
    cfg["scenario_switch"], cfg["observe_p_present"] = section, observe
    (out / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    return out


@pytest.mark.parametrize("section, words", [
    ("p_present", r"scenario_switch = 'p_present': must be a mapping"),
    ({}, r"scenario_switch fields \[\]: must be exactly \['p_present'\]"),
    ({"p_present": "x", "when": 1}, r"fields \['p_present', 'when'\]: must be exactly"),
    ({"p_present": "/tmp/other"}, r"scenario_switch.p_present = '/tmp/other': must be a folder name inside"),
    ({"p_present": "../ppo_position_distill_seed1"}, r"without '\.\.'"),
    ({"p_present": 3}, r"scenario_switch.p_present = 3"),
    ({"p_present": "missing"}, r"scenario_switch.p_present = 'missing' but .*missing is not a folder"),
])
def test_bad_sections_name_the_field(tmp_path, section, words):
    with pytest.raises(ConfigError, match=words):
        check_agent(_section(tmp_path, section))


def test_switch_needs_the_bit_and_a_matching_inner_agent(tmp_path):
    with pytest.raises(ConfigError, match="scenario_switch needs observe_p_present: true"):
        switch_settings({"name": "x", "scenario_switch": {"p_present": "p_present"}})
    folder = _section(tmp_path, {"p_present": "p_present"})
    shutil.copytree("agents/pretrained/ppo_position_lqr_residual_seed0", folder / "p_present")
    with pytest.raises(ConfigError, match=r"p_present: wrapper = .*'lqr'.*but the switching agent's is .*'lqr_reward'"):
        check_agent(folder)
    valid = _section(tmp_path, {"p_present": "p_present"}, name="valid")
    shutil.copytree(POSITION.format(1), valid / "p_present")
    check_agent(valid)
    nested = _section(tmp_path, {"p_present": "p_present"}, name="nested")
    shutil.copytree(valid, nested / "p_present")
    with pytest.raises(ConfigError, match="has a scenario_switch of its own; one level is allowed"):
        check_agent(nested)


def test_ship_switch_refuses_and_leaves_nothing(tmp_path, capsys):
    dest = tmp_path / "sw_seed0"
    with pytest.raises(ConfigError, match="task = 'speed', but the switching agent's is 'position'"):
        ship_switch(POSITION.format(0), f"{SWITCHED}/p_present", dest)
    assert not dest.exists()
    dest.mkdir()
    (dest / "keep.txt").write_text("mine")
    with pytest.raises(SystemExit, match="exists"):
        ship_main(["--switch", POSITION.format(0), POSITION.format(1), dest.name, "--to", str(tmp_path)])
    assert (dest / "keep.txt").read_text() == "mine" and sorted(p.name for p in dest.iterdir()) == ["keep.txt"]
    with pytest.raises(ConfigError, match="observe_p_present"):  # the absent agent must see the bit
        ship_switch(f"{SWITCHED}/p_present", f"{SWITCHED}/p_present", tmp_path / "nobit_seed0")
    assert not (tmp_path / "nobit_seed0").exists()


def test_training_and_search_refuse_a_switched_config(tmp_path):
    """A switch is composed of two trained agents: training or searching its config is refused by
    name (each policy is trained and searched in its own run)."""
    from agents.training import policy_search as ps
    from agents.training.train import train

    cfg = load_config(f"{SWITCHED}/config.yaml")
    with pytest.raises(ConfigError, match="policy_search on a scenario-switched agent"):
        ps.search_settings(cfg)
    with pytest.raises(ConfigError, match="scenario_switch is composed after training"):
        train({k: v for k, v in cfg.items() if k != "policy_search"}, seed=0, out_root=tmp_path)
    assert not any(tmp_path.iterdir())  # no run folder
