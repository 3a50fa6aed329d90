"""agents/: training pipeline, agent loading, and the evaluation harness (docs/agents.md)."""

import csv
import math

import gymnasium as gym
import numpy as np
import pytest
import yaml
from scipy import stats

import baselines
import sc_gym
from sc_gym.simulation.simulate import DEFAULT_SUBSTEP
from sc_gym.apps.commands import evaluate as ev
from agents import load_agent
from agents.agent import load_config, make_env, shipped_agents
from agents.evaluation.metrics import mean_ci, run_episode
from agents.evaluation.rollout import EVAL_SEED0, zero_residual
from sc_gym.apps.commands.train import main as train_main
from sc_gym import ConfigError
from sc_gym.env.wrappers import ResidualWrapper


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A smoke-size SAC run (short episodes, few steps) through the real training script."""
    root = tmp_path_factory.mktemp("runs")
    cfg = load_config("configs/agents/sac_position.yaml")
    cfg["name"] = "tiny_sac"
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "tau_end": 3.0}  # 30 steps per episode
    cfg["total_timesteps"] = 240
    cfg["hyperparameters"] = {**cfg["hyperparameters"], "learning_starts": 60, "batch_size": 32}
    cfg["eval"] = {"freq": 120, "episodes": 1}
    cfg["checkpoint_freq"] = 120
    p = root / "tiny.yaml"
    p.write_text(yaml.safe_dump(cfg))
    assert train_main(["--algo", "sac", "--config", str(p), "--seed", "3", "--out", str(root), "--no-progress"]) == 0
    return root / "tiny_sac_seed3"


def test_training_writes_model_config_logs_checkpoints(tiny_run):
    assert (tiny_run / "model.zip").is_file()
    cfg = yaml.safe_load((tiny_run / "config.yaml").read_text())
    assert cfg["seed"] == 3 and cfg["algo"] == "sac" and cfg["total_timesteps"] == 240
    assert any((tiny_run / "tb").iterdir())
    assert any((tiny_run / "checkpoints").glob("model_*_steps.zip"))
    assert (tiny_run / "final_model.zip").is_file() and (tiny_run / "best_model.zip").is_file()


def test_run_model_is_its_best_validated_checkpoint(tiny_run):
    """validation/costs.csv holds the start (0 steps) and every eval.freq steps on the same seeds;
    model.zip re-validated on those seeds gives exactly the lowest cost among the validations that
    succeed on every episode (the lowest of all when none does)."""
    import csv

    from agents.agent import algorithm_classes
    from agents.training.train import VALIDATION_SEED_OFFSET
    from agents.training.validation import episode_cost, read_curve

    curve = read_curve(tiny_run)
    assert curve[0, 0] == 0 and list(curve[1:, 0]) == [120, 240]
    cfg = yaml.safe_load((tiny_run / "config.yaml").read_text())
    model = algorithm_classes()["sac"].load(str(tiny_run / "model.zip"), device="cpu")
    env = make_env(cfg)
    seeds = [VALIDATION_SEED_OFFSET + i for i in range(cfg["eval"]["episodes"])]
    again = float(np.mean([episode_cost(model, env, s) for s in seeds]))
    with open(tiny_run / "validation" / "costs.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:3] == ["env_steps", "mean_cost", "success"] and rows[0][3:] == [f"seed_{s}" for s in seeds]
    ok = [float(r[1]) for r in rows[1:] if float(r[2]) == 1.0]  # checkpoints that succeed on every episode
    assert again == pytest.approx(min(ok) if ok else curve[:, 1].min(), rel=1e-12)


def test_loaded_agent_builds_its_env_and_predicts(tiny_run):
    agent = load_agent(tiny_run)
    assert agent.task == "position" and agent.name == "tiny_sac_seed3"
    env = agent.make_env(impact="gmb", randomize=False)
    assert isinstance(env, ResidualWrapper) and env.unwrapped.impact == "gmb"
    obs, _ = env.reset(seed=1_000_000)
    a = agent.predict(obs)
    assert env.action_space.contains(np.asarray(a, np.float32))
    assert np.array_equal(agent.predict(obs), a)  # deterministic


@pytest.mark.parametrize("path", sorted(__import__("pathlib").Path("configs/agents").glob("*.yaml")))
def test_every_shipped_config_builds_its_model(path, tmp_path):
    from agents.training.train import build_model

    cfg = load_config(path)
    env = make_env(cfg, tau_end=1.0)
    model = build_model(cfg, env, seed=0, tb_dir=tmp_path)
    assert type(model).__name__.lower() == cfg["algo"] and env.unwrapped.task == cfg["task"]
    env.close()


def test_train_rejects_mismatched_algo():
    with pytest.raises(SystemExit):
        train_main(["--algo", "td3", "--config", "configs/agents/sac_position.yaml", "--no-progress"])


def test_agents_with_the_same_folder_name_are_refused(tiny_run, tmp_path):
    with pytest.raises(SystemExit):
        ev.main(["--agents", str(tiny_run), str(tiny_run), "--out", str(tmp_path), "--no-progress"])


def test_load_agent_bad_folder(tmp_path):
    with pytest.raises(ConfigError, match="model.zip"):
        load_agent(tmp_path)


def test_episode_metrics_match_an_independent_simulate_run():
    """The harness's metrics of vsc_stabilizer equal those recomputed from simulate()."""
    env = ResidualWrapper(gym.make(sc_gym.ENV_ID, impact="cfm", substep=DEFAULT_SUBSTEP), base="vsc_stabilizer")  # simulate's sub-step
    m = run_episode(env, zero_residual, seed=EVAL_SEED0)
    core = env.unwrapped
    ctrl = baselines.make("vsc_stabilizer", core.model, scenario=core.scenario)
    traj = sc_gym.simulation.simulate(core.model, scenario=core.scenario, controller=ctrl, integrator="rk4")
    e = (traj.q[:, 0] - traj.xc[:, 0])[1:]
    G = traj.G_norm[1:]
    u = traj.u[:-1]
    dt = np.diff(traj.tau)
    assert m["rms_error"] == pytest.approx(math.sqrt(np.sum(dt * e**2) / np.sum(dt)), rel=1e-9)
    assert m["final_error"] == pytest.approx(abs(e[-1]), rel=1e-9)
    assert m["int_G2"] == pytest.approx(np.sum(dt * G**2), rel=1e-9)
    assert m["max_G"] == pytest.approx(G.max(), rel=1e-12)
    assert m["residual_G"] == pytest.approx(G[800:].max(), rel=1e-12)
    assert m["peak_current"] == pytest.approx(np.abs(u).max(), rel=1e-12)
    assert m["n_impacts"] == len(traj.impacts)
    assert m["impulse"] == pytest.approx(traj.impacts[0].impulse, rel=1e-12)
    assert m["success"] == 1.0 and m["diverged"] == 0.0


def test_mean_ci_is_student_t():
    x = np.array([1.0, 2.0, 4.0, 8.0, 9.0])
    m, h = mean_ci(x)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert m == pytest.approx(x.mean()) and h == pytest.approx((hi - lo) / 2)


def test_suite_runs_every_controller_and_the_agent(tiny_run, tmp_path):
    out = tmp_path / "eval"
    rc = ev.main(["--seeds", "2", "--tasks", "position", "--impacts", "gmb", "--agents", str(tiny_run), "--out", str(out), "--workers", "1",
                  "--no-progress"])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    whos = {r["controller"] for r in rows}
    assert set(baselines.names("position")) | {"agent:tiny_sac_seed3"} == whos
    for r in rows:
        assert int(r["seed"]) >= 1_000_000
        n = 1 if r["randomized"] == "0" else 2
        assert sum(1 for s in rows if s["controller"] == r["controller"] and s["task"] == r["task"]
                   and s["randomized"] == r["randomized"]) == n
    text = (out / "summary.md").read_text()
    for who in whos:
        assert who in text
    assert "agents vs the default controller" in text
    assert (out / "cost.png").stat().st_size > 0
    assert (out / "episodes.png").stat().st_size > 0
    assert (out / "learning_curves.png").stat().st_size > 0  # the agent's validation curve


def test_shipped_agents_are_v1_configurations_of_at_least_five_seeds():
    """agents/pretrained/<config>_seed<N>/: every shipped configuration has >= 5 training seeds, each
    a v1 agent whose config.yaml names env_id, task, algo and the wrapper (residual, base, scale),
    trained below the evaluation seeds, loadable, and predicting valid deterministic actions."""
    from agents.evaluation.statistics import configuration

    folders = shipped_agents()
    configs = {}
    for p in folders:
        configs.setdefault(configuration(p.name), []).append(p)
    assert configs and {load_config(p / "config.yaml")["task"] for p in folders} == {"position", "speed"}
    for config, runs in configs.items():
        assert len(runs) >= 5, config
        for p in runs:
            cfg = load_config(p / "config.yaml")
            assert p.name == f"{cfg['name']}_seed{cfg['seed']}" and cfg["seed"] < 500_000
            assert cfg["env_id"] == sc_gym.ENV_ID_V1 and cfg["algo"] in ("ppo", "sac", "td3")
            w = cfg["wrapper"]
            assert isinstance(w["residual"], bool) and {"residual", "base", "scale"} <= set(w)  # null for pure RL
    agent = load_agent(folders[0])
    env = agent.make_env()
    obs, _ = env.reset(seed=EVAL_SEED0)
    a = agent.predict(obs)
    assert env.action_space.contains(np.asarray(a, np.float32)) and np.array_equal(agent.predict(obs), a)


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_zero_initialised_residual_agent_reproduces_its_base(algo, tmp_path):
    """A residual agent as built for training (actor output layer zeroed, agents.training.residual) acts
    as its base controller: its deterministic episode equals the zero-residual episode bit for bit,
    impact and all; without the zero-init the same seeds give another episode."""
    from agents.training.train import build_model

    cfg = load_config(f"configs/agents/{algo}_position.yaml")
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "tau_end": 14.0}  # past the impact (tau ~12-13)

    def episode(policy):
        env = make_env(cfg)
        obs, _ = env.reset(seed=EVAL_SEED0)
        rows, done = [], False
        while not done:
            obs, r, term, trunc, info = env.step(policy(obs))
            rows.append(np.concatenate([obs, [r, info["current"]]]))
            done = term or trunc
        return np.array(rows), env

    base, env = episode(zero_residual)
    model = build_model(cfg, env, seed=0, tb_dir=tmp_path)
    got, _ = episode(lambda o: model.predict(o, deterministic=True)[0])
    np.testing.assert_array_equal(got, base)
    plain = build_model({**cfg, "wrapper": {**cfg["wrapper"], "zero_init": False}}, env, seed=0, tb_dir=tmp_path)
    other, _ = episode(lambda o: plain.predict(o, deterministic=True)[0])
    assert not np.array_equal(other, base)


def test_learning_curves_are_median_and_iqr_over_seeds(tmp_path, tiny_run):
    """Three synthetic runs of one configuration: the band is the per-step median and quartiles."""
    from agents.training.curves import curve_bands, plot_learning_curves

    rng = np.random.default_rng(0)
    runs, values = [], []
    for s in range(3):
        run = tmp_path / f"cfg_seed{s}"
        (run / "validation").mkdir(parents=True)
        v = rng.uniform(1, 10, 4)
        values.append(v)
        rows = "\n".join(f"{k * 100},{float(x)!r}" for k, x in enumerate(v))
        (run / "validation" / "costs.csv").write_text("env_steps,mean_cost\n" + rows + "\n")
        runs.append(run)
    b = curve_bands(runs)["cfg"]
    np.testing.assert_allclose(b["median"], np.median(values, axis=0))
    np.testing.assert_allclose(b["q75"], np.percentile(values, 75, axis=0))
    assert list(b["steps"]) == [0, 100, 200, 300] and b["n_runs"] == 3
    plot_learning_curves(runs + [tiny_run], tmp_path / "curves.png")
    assert (tmp_path / "curves.png").stat().st_size > 10_000


def test_learning_curves_carry_each_seed_forward_and_continue_with_the_search(tmp_path):
    """Runs validated at different env steps: the band runs on the union of their steps, each run
    at its last validation so far; a run's policy search continues its curve after training."""
    from agents.training.curves import curve_bands, read_curves

    def run(name, rows, search=None):
        folder = tmp_path / name
        for sub, data in (("", rows), ("search/", search)):
            if data is not None:
                (folder / sub / "validation").mkdir(parents=True, exist_ok=True)
                text = "env_steps,mean_cost\n" + "".join(f"{s},{v!r}\n" for s, v in data)
                (folder / sub / "validation" / "costs.csv").write_text(text)
        return folder

    a = run("cfg_seed0", [(0, 5.0), (100, 4.0), (200, 3.0)], search=[(0, 3.0), (50, 2.5), (90, 2.0)])
    b = run("cfg_seed1", [(0, 7.0), (150, 6.0), (200, 5.0)], search=[(0, 5.0), (60, 4.0), (90, 3.5)])
    np.testing.assert_array_equal(read_curves([a])[0], [[0, 5], [100, 4], [200, 3], [201, 3], [250, 2.5], [290, 2]])
    band = curve_bands([a, b])["cfg"]
    assert list(band["steps"]) == [0, 100, 150, 200, 201, 250, 260, 290]
    np.testing.assert_allclose(band["median"], [6.0, 5.5, 5.0, 4.0, 4.0, 3.75, 3.25, 2.75])  # (a + b) / 2, carried


def test_optuna_tune_runs_trials_into_sqlite_and_writes_the_summary(tmp_path):
    """Two tiny trials: each trains, returns its best validation cost; the SQLite study holds both
    (a second call adds to it) and the summary names the best."""
    import optuna

    from sc_gym.apps.commands import tune

    cfg = load_config("configs/agents/sac_position.yaml")
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "tau_end": 2.0}
    cfg["hyperparameters"] = {**cfg["hyperparameters"], "learning_starts": 10}
    cfg["eval"] = {"freq": 20, "episodes": 1}
    cfg["checkpoint_freq"] = 40
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(cfg))
    args = ["--config", str(p), "--trials", "1", "--steps", "40", "--out", str(tmp_path)]
    assert tune.main(args) == 0 and tune.main(args) == 0
    study = optuna.load_study(study_name=cfg["name"], storage=f"sqlite:///{tmp_path / (cfg['name'] + '.db')}")
    values = [t.value for t in study.trials]
    assert len(values) == 2 and all(np.isfinite(values))
    from agents.training.validation import read_curve
    run0 = tmp_path / f"{cfg['name']}_trial0_seed0"
    assert values[0] == pytest.approx(read_curve(run0)[:, 1].min())
    text = (tmp_path / f"{cfg['name']}_study.md").read_text()
    assert f"validation cost {min(values):.5g}" in text and "| 1 |" in text


@pytest.mark.parametrize("impact", ["none", "cfm"])
def test_vector_rollout_equals_single_env_episodes(impact, tiny_run):
    """The evaluation's vector face: all seeds of a cell at once give, per seed, the single env's
    episode bit for bit (return, every recorded signal, impacts, termination, success), for a
    controller and for a trained agent; a base without a compiled law has no vector face."""
    from agents.evaluation.rollout import EvalEntry as Entry, rollout, vector_rollout

    seeds = [EVAL_SEED0 + 3, EVAL_SEED0, EVAL_SEED0 + 7]
    for entry, task in [(Entry.controller("vsc_stabilizer"), "position"), (Entry.controller("vsc_speed"), "speed"),
                        (Entry.agent(tiny_run), "position")]:
        venv, policy = entry.open_vector(task, impact, True, len(seeds))
        batch = vector_rollout(venv, policy, seeds)
        env, policy1 = entry.open(task, impact, True)
        for seed, ep in zip(seeds, batch):
            ref = rollout(env, policy1, seed)
            assert ep.ret == ref.ret and ep.terminated == ref.terminated and ep.success == ref.success
            for key in ("tau", "tracking_error", "G_norm", "current", "axial_load_ratio"):
                np.testing.assert_array_equal(getattr(ep, key), getattr(ref, key), err_msg=f"{entry.label} {key}")
            assert [(e.tau_start, e.impulse) for e in ep.impacts] == [(e.tau_start, e.impulse) for e in ref.impacts]
    assert Entry.controller("vsc_shaped").open_vector("position", impact, True, 2) is None


def test_rms_current_rate_is_what_the_v1_reward_prices():
    """v1's current-rate term is -w_du ((U_k - U_{k-1})/limit)^2 per step with U_{-1} = 0: summed over
    an episode it equals -w_du * steps * rms_current_rate^2 / limit^2 (the metric from the applied
    currents alone, the term from the env's reward_terms)."""
    from agents.evaluation.metrics import rms_current_rate

    env = ResidualWrapper(gym.make(sc_gym.ENV_ID_V1, impact="cfm", randomize=True), base="vsc_stabilizer")
    env.reset(seed=EVAL_SEED0)
    rng = np.random.default_rng(0)
    currents, term = [], 0.0
    for _ in range(300):
        _, _, term_, trunc, info = env.step(rng.uniform(-0.5, 0.5, 1).astype(np.float32))
        currents.append(info["current"])
        term += info["reward_terms"]["current_rate"]
    limit = env.unwrapped.rig.current_limit
    w_du = yaml.safe_load(open("configs/env.yaml"))["reward_v1"]["w_du"]
    assert term < 0
    assert math.isclose(term, -w_du * len(currents) * rms_current_rate(currents) ** 2 / limit**2, rel_tol=1e-9)


def test_schedule_is_constant_or_linear_to_zero():
    """rl-zoo's ``lin_<v0>``: v0 at the start (SB3's progress_remaining = 1), 0 at the end, linear between."""
    from agents.training.train import schedule

    assert schedule(3e-4) == 3e-4
    lin = schedule("lin_3e-4")
    assert lin(1.0) == 3e-4 and lin(0.0) == 0.0 and math.isclose(lin(0.25), 7.5e-5)
    for bad in ("lin_x", "lin_-1", "fast", -1.0, True):
        with pytest.raises(ConfigError, match="learning_rate"):
            schedule(bad)


def test_best_validation_prefers_checkpoints_that_succeed(monkeypatch, tmp_path):
    """The kept model: the lowest cost among validations that succeed on every episode; a cheaper
    failing one never replaces it; before any success, the cheapest of all."""
    from types import SimpleNamespace

    import agents.training.validation as val

    saved = []
    cb = val.BestValidation(env=None, seeds=[1], freq=1, folder=tmp_path)
    cb.model = SimpleNamespace(save=lambda path: saved.append(cb.num_timesteps))
    (tmp_path / "validation").mkdir()
    script = [(50.0, False), (40.0, False), (60.0, True), (10.0, False), (55.0, True), (58.0, True)]
    for step, (cost, ok) in enumerate(script):
        episode = SimpleNamespace(ret=-cost, success=ok)
        monkeypatch.setattr(val, "validation_episodes", lambda *a, _e=episode, **k: [_e])
        cb.num_timesteps = step
        cb._validate()
    assert saved == [0, 1, 2, 4] and cb.best == 55.0 and cb.best_succeeds
