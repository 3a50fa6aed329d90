"""Expert distillation (agents.training.distill) and the fine-tuning start (agents.training.fine_tune).

The small case: the teacher is ``lqr_reward`` and the student a residual over ``lqr`` (Bryson
weights), position task without impact, on short episodes.  Ground truth is the teacher's own
episode cost, run by the env as a plain residual base: the shadow must reproduce it exactly when
it drives, and the distilled student must come close to it and far from its base.
"""

import numpy as np
import pytest

from agents.agent import ObsNormalizer, load_config, make_env, make_native_vec_env
from agents.evaluation.rollout import rollout, vector_rollout
from agents.training import distill as dm
from agents.training.train import VALIDATION_SEED_OFFSET, build_model, train
from agents.training.validation import read_curve, validation_costs
from sc_gym import ConfigError

TAU_END = 40.0  # a short position episode: 400 steps of 0.1 tau (the reference reaches its target)


def small_config(**changes) -> dict:
    cfg = load_config("configs/agents/ppo_position_distill.yaml")
    cfg.update(name="tiny_distill", n_envs=4, total_timesteps=2048, eval={"freq": 1024, "episodes": 2},
               checkpoint_freq=4096, observe_p_present=False)  # the env's own observation (tests/test_p_present.py)
    cfg["env_kwargs"] = {"task": "position", "impact": "none", "scenario": "lab", "randomize": True, "tau_end": TAU_END}
    cfg["wrapper"] = {"residual": True, "base": "lqr", "scale": 2.0}
    cfg["distill"] = {"expert": "lqr_reward", "rounds": 1, "episodes": 3, "epochs": 150, "batch_size": 256,
                      "learning_rate": 2e-3}
    cfg["fine_tune"] = {"value_warmup_rollouts": 2, "value_warmup_epochs": 2}
    cfg["hyperparameters"] = {**cfg["hyperparameters"], "n_steps": 128, "batch_size": 256, "n_epochs": 2,
                              "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -4.0}}
    cfg.pop("policy_search", None)  # PPO's fine-tuning alone; the search: tests/test_policy_search.py
    cfg.update(changes)
    return cfg


def base_cost(cfg, base, seed) -> float:
    """The episode cost of controller ``base`` run as the env's residual base with a zero residual."""
    env = make_env({**cfg, "wrapper": {**cfg["wrapper"], "base": base}})
    return -rollout(env, lambda obs: np.zeros(1, np.float32), seed).ret


def test_the_shadow_driven_by_its_expert_is_the_expert():
    """Round 0 drives the env with the residual that reproduces the expert: the episode is the
    expert's own (same cost to round-off), and every label's residual is within the scale."""
    cfg = small_config()
    seed = 123
    ep = dm.label_episode(cfg, "none", seed, "lqr_reward")
    assert ep["cost"] == pytest.approx(base_cost(cfg, "lqr_reward", seed), rel=1e-9)
    assert ep["obs"].shape == (int(TAU_END / 0.1), 17)
    assert np.abs(ep["u_expert"] - ep["u_base"]).max() < cfg["wrapper"]["scale"]
    # the base's labels are its own currents: the zero-residual episode of lqr gives the same
    lq = dm.label_episode(cfg, "none", seed, "lqr_reward", policy=lambda obs: np.zeros(1))
    assert lq["cost"] == pytest.approx(base_cost(cfg, "lqr", seed), rel=1e-9)
    assert lq["cost"] > 1.2 * ep["cost"]  # the teacher is worth imitating


def test_a_state_the_expert_cannot_label_ends_the_episode_there(monkeypatch, tmp_path):
    """An early student can drive the plant where the MPC's solve fails (a non-finite Gauss-Newton
    system raises in the Cholesky factorization): the episode's labels end at that state, the ones
    before it are the unfailing episode's, and the labelling job still writes its file."""
    cfg = small_config()
    seed, fail_at = 123, 57
    full = dm.label_episode(cfg, "none", seed, "lqr_reward")
    calls = {"n": 0}
    labels = dm.ExpertShadow.labels

    def failing(self, tau, xc, plant):
        if self._tau != float(tau):
            calls["n"] += 1
        if calls["n"] > fail_at:
            raise ValueError("array must not contain infs or NaNs")
        return labels(self, tau, xc, plant)

    monkeypatch.setattr(dm.ExpertShadow, "labels", failing)
    with pytest.warns(RuntimeWarning, match=f"could not label step {fail_at} "):
        cut = dm.label_episode(cfg, "none", seed, "lqr_reward")
    assert cut["expert_failed_at"] == fail_at and full["expert_failed_at"] == -1
    assert cut["obs"].shape == (fail_at, 17)
    np.testing.assert_array_equal(cut["obs"], full["obs"][:fail_at])
    np.testing.assert_array_equal(cut["u_expert"], full["u_expert"][:fail_at])
    assert 0 < cut["cost"] < full["cost"]  # the return of the steps taken
    calls["n"] = 0
    with pytest.warns(RuntimeWarning):
        paths = dm.label_round(cfg, tmp_path, 0, [seed], "lqr_reward")
    assert len(dm.load_labels(paths)["obs"]) == fail_at


@pytest.fixture(scope="module")
def distilled(tmp_path_factory):
    """BC + one DAgger round of lqr_reward into a residual PPO policy over lqr."""
    import torch

    torch.set_num_threads(1)
    cfg = small_config()
    folder = tmp_path_factory.mktemp("distill")
    model = build_model(cfg, make_env(cfg), 0, folder / "tb")
    norm = dm.distill(cfg, model, 0, folder, log=lambda s: None)
    return cfg, model, norm, folder


def test_the_distilled_policy_is_the_round_that_validates_best(distilled):
    """validation.csv has every round's student; the model is the cheapest succeeding one, and its
    validation cost, recomputed, is that row's."""
    import csv

    import torch
    from stable_baselines3 import PPO

    cfg, model, norm, folder = distilled
    with open(folder / "validation.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["round"]) for r in rows] == [0, 1]
    ok = [r for r in rows if float(r["success"]) == 1.0] or rows
    best = min(ok, key=lambda r: float(r["mean_cost"]))
    chosen = PPO.load(str(folder / f"student_round{best['round']}.zip"), device="cpu")
    for a, b in zip(model.policy.state_dict().values(), chosen.policy.state_dict().values()):
        assert torch.equal(a, b)
    ev = cfg["eval"]["episodes"]
    venv = make_native_vec_env(cfg, ev)
    again = np.mean(validation_costs(model, venv, [VALIDATION_SEED_OFFSET + i for i in range(ev)], norm))
    assert again == pytest.approx(float(best["mean_cost"]), rel=1e-9)


def test_distillation_reproduces_its_teacher(distilled):
    """On held-out plants (validation seeds) the student's cost is within 3 % of the teacher's and
    far below its base's, whose cost is 1.2x or more the teacher's."""
    cfg, model, norm, _ = distilled
    seeds = [VALIDATION_SEED_OFFSET + 40 + i for i in range(3)]
    venv = make_native_vec_env(cfg, len(seeds))
    student = np.mean(validation_costs(model, venv, seeds, norm))
    teacher = np.mean([base_cost(cfg, "lqr_reward", s) for s in seeds])
    base = np.mean([-e.ret for e in vector_rollout(venv, lambda o: np.zeros((len(o), 1), np.float32), seeds)])
    assert base > 1.2 * teacher
    assert student == pytest.approx(teacher, rel=0.03)


def test_labels_are_cached_and_a_run_resumes_without_relabelling(distilled):
    cfg, _, _, folder = distilled
    files = sorted((folder / "labels").rglob("*.npz"))
    assert len(files) == 2 * cfg["distill"]["episodes"]
    stamps = [f.stat().st_mtime_ns for f in files]
    seeds = dm.episode_seeds(0, 0, cfg["distill"]["episodes"])
    again = dm.label_round(cfg, folder / "labels", 0, seeds, "lqr_reward")
    assert [f.stat().st_mtime_ns for f in files] == stamps and set(again) <= set(files)
    # a missing episode (a job stopped before its file was written) is labelled again, alone
    files[0].unlink()
    dm.label_round(cfg, folder / "labels", 0, seeds, "lqr_reward")
    assert files[0].is_file() and [f.stat().st_mtime_ns for f in files[1:]] == stamps[1:]
    assert not list((folder / "labels").rglob("*.tmp*"))
    data = dm.load_labels(files)
    assert len(data["obs"]) == len(files) * int(TAU_END / 0.1) and data["scale"] == cfg["wrapper"]["scale"]


def test_a_resumed_distillation_is_the_first_one(distilled, tmp_path):
    """Rerun on the same folder: nothing is labelled, round 0's student is reloaded instead of
    refitted, the last round is refitted from its weights, and the policy is the first run's."""
    import shutil

    import torch

    cfg, model, _, folder = distilled
    copy = tmp_path / "d"
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("tb"))
    files = sorted((copy / "labels").rglob("*.npz"))
    stamps = [f.stat().st_mtime_ns for f in files]
    again = build_model(cfg, make_env(cfg), 0, tmp_path / "tb")
    lines = []
    dm.distill(cfg, again, 0, copy, log=lines.append)
    assert "fitted before" in lines[0] and "BC mse" in lines[1]
    assert [f.stat().st_mtime_ns for f in sorted((copy / "labels").rglob("*.npz"))] == stamps
    for a, b in zip(again.policy.state_dict().values(), model.policy.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6)


def test_labelling_seeds_are_training_seeds():
    seeds = [s for r in range(10) for s in dm.episode_seeds(29, r, 1000)]
    assert max(seeds) < VALIDATION_SEED_OFFSET and len(set(seeds)) == len(seeds)
    with pytest.raises(ConfigError, match="round"):
        dm.episode_seeds(0, 10, 16)


@pytest.mark.parametrize("field, value, match", [
    ("rounds", -1, "distill.rounds = -1: must be a whole number >= 0"),
    ("episodes", 0, "distill.episodes = 0"),
    ("learning_rate", "fast", "distill.learning_rate = 'fast'"),
    ("teacher", "mpc", "distill field\\(s\\) \\['teacher'\\] unknown"),
    ("input_noise", -0.1, "distill.input_noise = -0.1: must be a number >= 0"),
    ("input_noise", "much", "distill.input_noise = 'much'"),
    ("hold_weight", 0, "distill.hold_weight = 0: must be a number > 0"),
    ("hold_weight", float("nan"), "distill.hold_weight = nan"),
])
def test_a_bad_distill_section_is_refused_before_any_run_folder(tmp_path, field, value, match):
    cfg = small_config()
    cfg["distill"] = {**cfg["distill"], field: value}
    with pytest.raises(ConfigError, match=match):
        train(cfg, 0, tmp_path, progress=False)
    assert not any(tmp_path.iterdir())


@pytest.fixture(scope="module")
def tuned_run(tmp_path_factory):
    """A smoke-size distill + fine-tune run."""
    return train(small_config(), 0, tmp_path_factory.mktemp("runs"), progress=False)


def test_fine_tuning_from_the_distilled_start_does_not_lose_it(tuned_run):
    """The run's first validation is the distilled student (the start), its critic warmed up with
    the actor untouched; the shipped model is never worse on validation than that start."""
    cfg, run = small_config(), tuned_run
    curve = read_curve(run)
    from stable_baselines3 import PPO

    student = PPO.load(run / "distill" / "distilled.zip", device="cpu")
    norm = ObsNormalizer.load(run / "distill")
    seeds = [VALIDATION_SEED_OFFSET + i for i in range(cfg["eval"]["episodes"])]
    venv = make_native_vec_env(cfg, len(seeds))
    start = np.mean(validation_costs(student, venv, seeds, norm))
    assert curve[0, 0] == 0 and curve[0, 1] == pytest.approx(start, rel=1e-9)
    shipped = PPO.load(run / "model.zip", device="cpu")
    saved = ObsNormalizer.load(run)
    assert np.array_equal(saved.mean, norm.mean) and np.array_equal(saved.var, norm.var)  # frozen statistics
    assert np.mean(validation_costs(shipped, venv, seeds, saved)) <= start + 1e-12
    assert np.mean(validation_costs(shipped, venv, seeds, saved)) == pytest.approx(curve[:, 1].min(), rel=1e-9)
    teacher = np.mean([base_cost(cfg, "lqr_reward", s) for s in seeds])
    assert start == pytest.approx(teacher, rel=0.03)


def test_the_value_warm_up_fits_the_critic_and_leaves_the_actor(tmp_path):
    """After the warm-up the critic predicts the start policy's discounted returns on a fresh
    rollout better than the fresh critic did; the actor (mean and log-std) is bit for bit the same."""
    import copy

    import torch

    from agents.training.fine_tune import warm_up_value
    from agents.training.train import make_training_env

    torch.set_num_threads(1)
    cfg = small_config()
    cfg.pop("distill")
    env = make_training_env(cfg, 3)
    model = build_model(cfg, env, 3, tmp_path / "tb")
    actor = copy.deepcopy([p.detach().clone() for p in
                           [*model.policy.mlp_extractor.policy_net.parameters(), *model.policy.action_net.parameters(),
                            model.policy.log_std]])

    def value_error():
        model.rollout_buffer.gae_lambda = 1.0
        model._setup_learn(1, callback=None, reset_num_timesteps=True)
        from stable_baselines3.common.callbacks import CallbackList

        cb = CallbackList([])
        cb.init_callback(model)
        model.collect_rollouts(model.env, cb, model.rollout_buffer, n_rollout_steps=model.n_steps)
        b = model.rollout_buffer
        with torch.no_grad():
            v = model.policy.predict_values(torch.as_tensor(b.observations.reshape(-1, b.observations.shape[-1])))
        model.rollout_buffer.gae_lambda = cfg["hyperparameters"]["gae_lambda"]
        return float(np.mean((v.numpy().ravel() - b.returns.ravel()) ** 2))

    before = value_error()
    steps = warm_up_value(model, 4, 5)
    after = value_error()
    assert steps == 4 * cfg["hyperparameters"]["n_steps"] * cfg["n_envs"]
    assert after < 0.5 * before
    now = [*model.policy.mlp_extractor.policy_net.parameters(), *model.policy.action_net.parameters(),
           model.policy.log_std]
    assert all(torch.equal(a, b.detach()) for a, b in zip(actor, now))


def test_a_shipped_run_brings_its_start_as_an_agent(tuned_run, tmp_path):
    """agents.training.ship: the fine-tuned agent and its distilled start load as agents; the
    start's validation episodes give the first point of the run's learning curve; the DAgger
    curve lists every labelled round."""
    from agents import load_agent
    from agents.training.ship import ship_run

    written = ship_run(tuned_run, tmp_path)
    assert [p.name for p in written] == ["tiny_distill_seed0", "tiny_distill_start_seed0"]
    tuned, start = load_agent(written[0]), load_agent(written[1])
    assert start.config["name"] == "tiny_distill_start" and start.config["start_of"] == "tiny_distill"
    seeds = [VALIDATION_SEED_OFFSET + i for i in range(tuned.config["eval"]["episodes"])]
    venv = make_native_vec_env(start.config, len(seeds))  # as the validation ran: all seeds in one batch
    costs = validation_costs(start.model, venv, seeds, start.obs_normalizer)
    assert np.mean(costs) == pytest.approx(read_curve(tuned_run)[0, 1], rel=1e-12)
    import csv

    with open(written[0] / "distill" / "rounds.csv", newline="") as fh:
        rounds = list(csv.DictReader(fh))
    assert [int(r["round"]) for r in rounds] == [0, 1] and float(rounds[0]["beta"]) == 1.0
    assert int(rounds[-1]["labels"]) == 2 * 3 * int(TAU_END / 0.1)
    chosen = [r for r in rounds if r["selected"] == "1"]
    assert len(chosen) == 1 and float(chosen[0]["validation_cost"]) == pytest.approx(np.mean(costs), rel=1e-12)


def test_a_rerun_with_another_scale_refits_on_the_cached_labels(distilled):
    """Labels are currents (A), so a config with another residual scale refits on the states
    already labelled: no episode is labelled again, every round is refitted (the old students were
    fitted for the old scale and are not candidates), and the new student still reproduces the
    teacher."""
    import torch

    cfg0, _, _, folder = distilled
    files = sorted((folder / "labels").rglob("*.npz"))
    stamps = [f.stat().st_mtime_ns for f in files]
    cfg = small_config(wrapper={**cfg0["wrapper"], "scale": 1.0})
    model = build_model(cfg, make_env(cfg), 0, folder / "tb")
    lines = []
    norm = dm.distill(cfg, model, 0, folder, log=lines.append)
    assert sorted((folder / "labels").rglob("*.npz")) == files and [f.stat().st_mtime_ns for f in files] == stamps
    assert "BC mse" in lines[0] and "BC mse" in lines[1] and "validates best" in lines[2] and len(lines) == 3
    assert [r.split(",")[0] for r in (folder / "validation.csv").read_text().split()[1:]] == ["0", "1"]
    seeds = [VALIDATION_SEED_OFFSET + 40 + i for i in range(3)]
    venv = make_native_vec_env(cfg, len(seeds))
    teacher = np.mean([base_cost(cfg, "lqr_reward", s) for s in seeds])
    assert np.mean(validation_costs(model, venv, seeds, norm)) == pytest.approx(teacher, rel=0.03)


def _tiny_policy():
    import torch

    torch.manual_seed(0)
    cfg = small_config()
    return build_model(cfg, make_env(cfg), 0, None).policy


def test_hold_weights_weight_the_holding_half_of_each_episode_by_least_squares():
    """With the same observation everywhere the policy can only output one action, and the
    weighted least squares' minimiser is the weighted mean of the targets: a first half at -0.2
    and a second half at +0.4, the second weighted 3x, give (0.5 (-0.2) + 1.5 (0.4)) / 2 = 0.25
    (equal weights: 0.1)."""
    import torch

    n = 400
    obs = np.zeros((n, 17), np.float32)
    obs[:, 2] = np.linspace(0.0, 1.0, n, endpoint=False)  # tau_frac: the first half <= 0.5
    target = np.where(obs[:, 2] > 0.5, 0.4, -0.2)
    w = dm.hold_weights(obs, 2, 3.0)
    assert w[n // 2 - 1] == 1.0 and w[n // 2 + 1] == 3.0 and dm.hold_weights(obs, 2, 1.0) is None
    for weights, expected in [(w, 0.25), (None, 0.1)]:
        policy = _tiny_policy()
        flat = np.zeros_like(obs)  # the policy sees nothing that tells the halves apart
        dm.fit_policy(policy, flat, target, epochs=600, batch_size=n, learning_rate=1e-2, weights=weights)
        with torch.no_grad():
            out = dm.policy_mean(policy, torch.zeros((1, 17))).item()
        assert out == pytest.approx(expected, abs=5e-3)


def test_input_noise_smooths_the_fit():
    """Training with input noise is a penalty on the fit's gradient (Bishop 1995): fitted to a
    trend with a wiggle along one feature, the noiseless fit follows the wiggle and the noisy one
    (std 0.5, more than the wiggle's 1/4 rad scale) has half its mean |d action / d input| or
    less, while it still follows the trend."""
    import torch

    rng = np.random.default_rng(0)
    n = 2000
    obs = np.zeros((n, 17), np.float32)
    obs[:, 3] = rng.uniform(-2.0, 2.0, n)
    target = 0.3 * np.tanh(obs[:, 3]) + 0.1 * np.sin(4.0 * obs[:, 3])
    slopes, mse, at = [], [], []
    for noise in (0.0, 0.5):
        policy = _tiny_policy()
        dm.fit_policy(policy, obs, target, epochs=300, batch_size=200, learning_rate=3e-3, input_noise=noise, seed=1)
        x = torch.tensor(obs, requires_grad=True)
        dm.policy_mean(policy, x).sum().backward()
        slopes.append(float(x.grad[:, 3].abs().mean()))
        with torch.no_grad():
            mse.append(float(((dm.policy_mean(policy, torch.as_tensor(obs)).numpy().ravel() - target) ** 2).mean()))
            at.append(float(dm.policy_mean(policy, torch.as_tensor(1.5 * np.eye(17, dtype=np.float32)[[3]]))))
    assert mse[0] < 1e-3 < mse[1] < 0.01  # the wiggle's mean square is 0.005
    assert slopes[1] < 0.6 * slopes[0]
    assert at[1] == pytest.approx(0.3 * np.tanh(1.5), abs=0.05)


def test_a_rerun_with_other_fit_settings_refits_every_round(distilled, tmp_path):
    """A student is reused only if it was fitted with the config's fit settings: with input noise
    every round is fitted again on the cached labels (nothing is relabelled)."""
    import shutil

    cfg0, _, _, folder = distilled
    copy = tmp_path / "d"
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("tb"))
    stamps = [f.stat().st_mtime_ns for f in sorted((copy / "labels").rglob("*.npz"))]
    cfg = small_config(distill={**cfg0["distill"], "input_noise": 0.05, "hold_weight": 2.0})
    lines = []
    dm.distill(cfg, build_model(cfg, make_env(cfg), 0, tmp_path / "tb"), 0, copy, log=lines.append)
    assert "BC mse" in lines[0] and "BC mse" in lines[1]
    assert [f.stat().st_mtime_ns for f in sorted((copy / "labels").rglob("*.npz"))] == stamps
    side = __import__("json").loads((copy / "student_round1.residual.json").read_text())
    assert side["fit"]["input_noise"] == 0.05 and side["fit"]["hold_weight"] == 2.0
