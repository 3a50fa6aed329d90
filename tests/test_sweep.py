"""agents.training.sweep / agents.evaluation.executor: seed sweeps on a local process pool and as Ray tasks."""

import zipfile

import pytest

from agents.agent import load_config
from agents.evaluation.executor import run_jobs
from sc_gym.apps.commands.sweep import main as sweep_main
from agents.training.sweep import sweep, sweep_jobs
from sc_gym import ConfigError


def _tiny_ppo(name="tiny_ppo"):
    """A smoke-size residual PPO config on the native vector env (30-step episodes)."""
    cfg = load_config("configs/agents/ppo_position.yaml")
    cfg.update(name=name, n_envs=2, vectorization_mode="vector_entry_point", total_timesteps=256,
               eval={"freq": 128, "episodes": 1}, checkpoint_freq=128)
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "tau_end": 3.0}
    cfg["hyperparameters"] = {**cfg["hyperparameters"], "n_steps": 64, "batch_size": 64, "n_epochs": 2}
    return cfg


def _policy_params(run):
    """The raw bytes of a run's final policy weights (model.zip holds them as policy.pth)."""
    with zipfile.ZipFile(run / "final_model.zip") as z:
        return z.read("policy.pth")


def _curve(run):
    return (run / "validation" / "costs.csv").read_text()


def _square(x):
    return x * x


@pytest.mark.parametrize("workers", [1, 2])
def test_run_jobs_returns_every_result(workers):
    got = []
    run_jobs(_square, list(range(5)), got.append, workers=workers)
    assert sorted(got) == [0, 1, 4, 9, 16]


def test_run_jobs_rejects_bad_arguments():
    with pytest.raises(ConfigError, match="executor = 'dask'"):
        run_jobs(_square, [1], print, executor="dask")
    with pytest.raises(ConfigError, match="workers = 0"):
        run_jobs(_square, [1], print, workers=0)


def test_ray_sweep_equals_the_local_pool_sweep(tmp_path):
    """Two seeds trained by a local pool of 2 and by Ray tasks (ray.init(num_cpus=2)) give the same
    runs bit for bit: the same learned weights and the same validation curves.  The training has
    moved the policy (its weights differ between seeds)."""
    ray = pytest.importorskip("ray")
    cfg = _tiny_ppo()
    local, remote = tmp_path / "local", tmp_path / "ray"
    runs = sweep([cfg], [0, 1], local, workers=2, executor="process")
    assert sorted(p.name for p in runs) == ["tiny_ppo_seed0", "tiny_ppo_seed1"]
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        sweep([cfg], [0, 1], remote, workers=2, executor="ray")
    finally:
        ray.shutdown()
    for name in ("tiny_ppo_seed0", "tiny_ppo_seed1"):
        assert (remote / name / "model.zip").exists()
        assert _policy_params(local / name) == _policy_params(remote / name)
        assert _curve(local / name) == _curve(remote / name)
    assert _policy_params(local / "tiny_ppo_seed0") != _policy_params(local / "tiny_ppo_seed1")


def test_sweep_skips_finished_runs_and_rejects_bad_input(tmp_path):
    cfg = _tiny_ppo()
    (tmp_path / "tiny_ppo_seed0").mkdir()
    (tmp_path / "tiny_ppo_seed0" / "model.zip").write_bytes(b"")
    assert [j.seed for j in sweep_jobs([cfg], [0, 1], tmp_path)] == [1]
    with pytest.raises(ConfigError, match="each seed once"):
        sweep([cfg], [1, 1], tmp_path)
    with pytest.raises(ConfigError, match="share run folders"):
        sweep([cfg, cfg], [1], tmp_path)


def test_sweep_command_bad_config_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        sweep_main(["--configs", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "error: agent config not found" in err[-1] and "missing.yaml" in err[-1]
    assert not (tmp_path / "o").exists()
