"""Observation normalization in training (``normalize_obs: true``): the statistics are saved with the
model and used wherever the agent acts (validation, agents.load_agent, the evaluation)."""

import numpy as np
import pytest
import yaml

from agents import load_agent
from agents.agent import ObsNormalizer, load_config
from agents.training.train import VALIDATION_SEED_OFFSET, make_validation_env, train
from agents.training.validation import read_curve, validation_costs
from agents.evaluation.rollout import rollout


@pytest.fixture(scope="module")
def norm_run(tmp_path_factory):
    """A smoke-size residual PPO run on 2 native sub-envs with normalized observations."""
    cfg = load_config("configs/agents/ppo_position.yaml")
    cfg.update(name="tiny_norm", n_envs=2, total_timesteps=512, eval={"freq": 256, "episodes": 2}, checkpoint_freq=256,
               normalize_obs=True)
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "tau_end": 3.0}
    cfg["hyperparameters"] = {**cfg["hyperparameters"], "n_steps": 64, "batch_size": 64, "n_epochs": 2}
    return train(cfg, 1, tmp_path_factory.mktemp("runs"), progress=False)


def test_statistics_are_saved_with_the_best_and_the_final_model(norm_run):
    best, final = ObsNormalizer.load(norm_run), np.load(norm_run / f"final_{ObsNormalizer.FILE}")
    assert best is not None and best.mean.shape == (17,) and np.all(best.var > 0)
    assert (norm_run / f"best_{ObsNormalizer.FILE}").read_bytes() == (norm_run / ObsNormalizer.FILE).read_bytes()
    assert not np.array_equal(best.mean, np.zeros(17)) and final["mean"].shape == (17,)


def test_loaded_agent_normalizes_as_sb3_and_reproduces_its_best_validation(norm_run):
    """The loaded agent's action is the model's action on SB3's VecNormalize formula applied to the
    raw observation, and its single-env episodes on the validation seeds give exactly the lowest
    cost of the validation curve (the vector validation used the statistics saved with the model)."""
    agent = load_agent(norm_run)
    z = np.load(norm_run / ObsNormalizer.FILE)
    env = agent.make_env()
    obs, _ = env.reset(seed=VALIDATION_SEED_OFFSET)
    by_hand = np.clip((obs - z["mean"]) / np.sqrt(z["var"] + z["eps"]), -z["clip"], z["clip"]).astype(np.float32)
    assert np.array_equal(agent.predict(obs), agent.model.predict(by_hand, deterministic=True)[0])
    cfg = yaml.safe_load((norm_run / "config.yaml").read_text())
    seeds = [VALIDATION_SEED_OFFSET + i for i in range(cfg["eval"]["episodes"])]
    best = read_curve(norm_run)[:, 1].min()
    venv = make_validation_env(cfg, len(seeds))  # as the validation ran: all seeds in one batch
    assert float(np.mean(validation_costs(agent.model, venv, seeds, agent.obs_normalizer))) == best
    # one row at a time on the single env: torch's batched and single-row matmuls differ in the last
    # bits, so the episodes agree to ~1e-10, not bit for bit (a wrong normalizer is off by far more)
    again = float(np.mean([-rollout(env, agent.predict, s).ret for s in seeds]))
    assert again == pytest.approx(best, rel=1e-8)


def test_a_missing_normalizer_is_a_clear_error(norm_run, tmp_path):
    import shutil

    from sc_gym import ConfigError

    broken = tmp_path / "broken"
    shutil.copytree(norm_run, broken)
    (broken / ObsNormalizer.FILE).unlink()
    with pytest.raises(ConfigError, match="normalize_obs: true but obs_normalizer.npz is missing"):
        load_agent(broken)
