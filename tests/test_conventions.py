"""Ecosystem conventions and the first run (issue 17, items 8 and 9): the made env's
``spec.max_episode_steps``, the SB3 vector env with episode statistics, the render view keeping P
in frame, and the one-line notice of the env core's first compile."""

import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sc_gym
from sc_gym.env import warmup
from sc_gym.env.render import view_limits
from sc_gym.wrappers import ResidualWrapper

ROOT = Path(__file__).resolve().parent.parent
TAB_RED = np.array([214, 39, 40])  # matplotlib's "tab:red": the colour of slider P's box
TAB_GREEN = np.array([44, 160, 44])  # slider B's


def _episode_length(env) -> tuple[int, dict]:
    """Steps until the episode ends (zero current), and the last step's info."""
    env.reset(seed=0)
    n = 0
    while True:
        _, _, term, trunc, info = env.step(np.zeros(1, dtype=np.float32))
        n += 1
        if term or trunc:
            assert trunc and not term, f"the episode diverged at step {n}"
            return n, info


def _wrappers(env) -> list:
    names = []
    while isinstance(env, gym.Wrapper):
        names.append(type(env).__name__)
        env = env.env
    return names


# ---------------------------------------------------------------------------------------- spec
@pytest.mark.parametrize("env_id", [sc_gym.ENV_ID, sc_gym.ENV_ID_V1])
@pytest.mark.parametrize("overrides", [{}, {"tau_end": 3.0}, {"control_dt": 0.25, "tau_end": 2.0},
                                       {"control_dt": 0.3, "tau_end": 1.0}])
@pytest.mark.filterwarnings("ignore:.*SliderCrankImpact-v0 is out of date:DeprecationWarning")
def test_spec_max_episode_steps_is_the_episode_length(env_id, overrides):
    """spec.max_episode_steps is the number of steps an episode takes before the env truncates it
    (make-time overrides included), and make adds no TimeLimit (the env truncates itself)."""
    env = gym.make(env_id, **overrides)
    assert "TimeLimit" not in _wrappers(env)
    n, info = _episode_length(env)
    assert env.spec.max_episode_steps == n
    assert info["tau"] == pytest.approx(env.unwrapped.tau_end)  # the env's own truncation, at tau_end
    assert "success" in info  # written by the env at its own episode end


@pytest.mark.filterwarnings("ignore:.*SliderCrankImpact-v0 is out of date:DeprecationWarning")
def test_env_made_from_the_spec_truncates_at_the_same_step():
    """gymnasium.make(env.spec) adds a TimeLimit of the spec's length: it ends the episode at the
    step the env does, never before (the env's own end info is there)."""
    env = gym.make(sc_gym.ENV_ID_V1, tau_end=2.5)
    again = gym.make(env.spec)
    assert "TimeLimit" in _wrappers(again)
    n, info = _episode_length(again)
    assert n == env.spec.max_episode_steps == again.spec.max_episode_steps == 25
    assert "success" in info and info["tau"] == pytest.approx(2.5)


def test_max_episode_steps_given_to_make_is_kept():
    env = gym.make(sc_gym.ENV_ID_V1, tau_end=2.0, max_episode_steps=7)
    assert env.spec.max_episode_steps == 7
    n, info = _episode_length(env)
    assert n == 7 and "success" not in info  # TimeLimit's truncation, before the env's end


def test_spec_of_a_directly_made_env_is_none():
    from sc_gym.env import SliderCrankImpactEnv

    assert SliderCrankImpactEnv(tau_end=1.0).spec is None


# ---------------------------------------------------------------------------------------- SB3
def _ppo_episodes(venv) -> list:
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=64)
    return list(model.ep_info_buffer)


def test_sb3_helper_gives_the_logger_episodes():
    """With make_sb3_vec_env SB3's episode buffer fills (episodes of the env's length, the return
    summed over the episode's rewards); over Sb3VecEnv alone it stays empty."""
    pytest.importorskip("stable_baselines3")
    from agents.vec_env import Sb3VecEnv, make_sb3_vec_env

    episodes = _ppo_episodes(make_sb3_vec_env(sc_gym.ENV_ID_V1, num_envs=2, tau_end=2.0))
    assert len(episodes) == 2  # one rollout of 32 steps of each of 2 envs, 20 steps an episode
    assert all(ep["l"] == 20 for ep in episodes)
    assert all(np.isfinite(ep["r"]) and ep["r"] < 0.0 for ep in episodes)  # costs
    bare = Sb3VecEnv(gym.make_vec(sc_gym.ENV_ID_V1, num_envs=2, vectorization_mode="vector_entry_point", tau_end=2.0))
    assert _ppo_episodes(bare) == []


def test_sb3_helper_returns_match_the_rewards():
    """The monitored return of an episode is the sum of the rewards the vector env gave."""
    pytest.importorskip("stable_baselines3")
    from agents.vec_env import make_sb3_vec_env

    venv = make_sb3_vec_env(sc_gym.ENV_ID_V1, num_envs=2, tau_end=1.5)
    venv.seed(3)
    venv.reset()
    total = np.zeros(2)
    for k in range(15):
        _, rew, done, infos = venv.step(np.full((2, 1), 0.3 * np.sin(k), dtype=np.float32))
        total += rew
    assert done.all()
    for i in range(2):
        assert infos[i]["episode"]["l"] == 15
        assert infos[i]["episode"]["r"] == pytest.approx(total[i], rel=1e-6)


def test_sb3_helper_rejects_env_arguments_with_a_vector_env():
    pytest.importorskip("stable_baselines3")
    from agents.vec_env import make_sb3_vec_env

    venv = gym.make_vec(sc_gym.ENV_ID_V1, num_envs=1, vectorization_mode="vector_entry_point", tau_end=1.0)
    with pytest.raises(TypeError, match="env id"):
        make_sb3_vec_env(venv, tau_end=2.0)


def test_training_env_of_a_vector_config_records_episodes():
    """agents.train's training env (n_envs > 1) is the helper's: a VecMonitor over Sb3VecEnv."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.agent import load_config
    from agents.train import make_training_env
    from agents.vec_env import Sb3VecEnv

    cfg = load_config(ROOT / "configs" / "agents" / "ppo_position.yaml")
    cfg["n_envs"] = 2
    cfg["normalize_obs"] = False
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "tau_end": 1.0}
    env = make_training_env(cfg, seed=0)
    assert isinstance(env, VecMonitor) and isinstance(env.venv, Sb3VecEnv)
    env.reset()
    for _ in range(10):
        _, _, done, infos = env.step(np.zeros((2, 1), dtype=np.float32))
    assert done.all() and all(info["episode"]["l"] == 10 for info in infos)


# ---------------------------------------------------------------------------------------- render
def _pixels(frame, colour) -> np.ndarray:
    """(row, col) of the pixels of exactly ``colour``."""
    return np.argwhere(np.all(frame == colour, axis=-1))


def test_render_keeps_P_and_B_in_frame_over_a_lab_episode():
    """Over a whole lab episode under the default base controller (B strikes P at tau ~ 12, P then
    slides on to x_P ~ 1.1 m), every frame shows P's box and B's box, at the columns where the view
    puts x_P and x_B."""
    env = ResidualWrapper(gym.make(sc_gym.ENV_ID_V1, render_mode="rgb_array"), base="default")
    env.reset(seed=0)
    u = env.unwrapped
    r, l = u.rig.crank_length, u.rig.rod_length
    far, k = 0.0, 0
    while True:
        _, _, term, trunc, _ = env.step(np.zeros(1, dtype=np.float32))
        k += 1
        if k % 25 == 0 or term or trunc:
            frame = env.render()
            plant = u.plant_state
            x_B = u.plant_model.x_B(plant.q)
            (x0, x1), _ = view_limits(r, l, x_B, plant.x_P)
            W = frame.shape[1]
            for colour, x in ((TAB_RED, plant.x_P), (TAB_GREEN, x_B)):
                if colour is TAB_GREEN and abs(x_B - plant.x_P) < 0.02:
                    continue  # B behind P's box (drawn over it) at the contact
                px = _pixels(frame, colour)
                assert len(px) >= 4, f"step {k}: the box at x = {x:.3f} m is not in the frame"
                col = (x - x0) / (x1 - x0) * W  # where the view puts it
                assert abs(px[:, 1].mean() - col) < 3.0, f"step {k}: box at column {px[:, 1].mean():.1f}, not {col:.1f}"
            far = max(far, plant.x_P)
        if term or trunc:
            break
    assert trunc and far > l + r + 0.3  # P left the mechanism's reach by far (the fixed view ended at l + r + 0.08)


def test_view_limits_are_the_fixed_view_while_the_sliders_are_in_it():
    (x0, x1), (y0, y1) = view_limits(0.06, 0.3, 0.3, 0.33)
    assert (x0, x1, y0, y1) == pytest.approx((-0.09, 0.44, -0.09, 0.09))
    (x0, x1), (y0, y1) = view_limits(0.06, 0.3, 0.3, 1.0)
    assert x1 == pytest.approx(1.03) and x0 == pytest.approx(-0.09)
    assert (y1 - y0) / (x1 - x0) == pytest.approx(0.18 / 0.53)  # zoomed out as a whole
    (x0, x1), _ = view_limits(0.06, 0.3, 0.3, -0.5)  # P on the other side
    assert x0 == pytest.approx(-0.53)


# ---------------------------------------------------------------------------------------- notice
def _python(code: str, cache_dir) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir), "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


NOTICE = "sc_gym: compiling the env core once, about {} s; cached in ".format(warmup.COLD_COMPILE_S)


def test_notice_on_a_cold_cache_goes_to_stderr_without_warnings(tmp_path):
    """On an empty cache (a fresh NUMBA_CACHE_DIR) the check says cold and the notice is one line on
    stderr naming the cache folder; no warning is raised (Gymnasium's and SB3's checkers stay
    silent).  The notice is checked by the detection alone: nothing compiles here."""
    code = ("import warnings\n"
            "from sc_gym.env import warmup\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            "    cold = warmup.core_cache_is_cold()\n"
            "    shown = warmup.notice_if_cold()\n"
            "    again = warmup.notice_if_cold()\n"
            "print(cold, shown, again, len(w), warmup.core_cache_dir())\n")
    out = _python(code, tmp_path)
    assert out.returncode == 0, out.stderr
    cold, shown, again, n_warn, cache = out.stdout.split()
    assert (cold, shown, again, n_warn) == ("True", "True", "False", "0")  # once a process
    assert Path(cache).parent == tmp_path
    lines = out.stderr.splitlines()
    assert lines == [NOTICE + cache]


def test_notice_follows_the_users_logging(tmp_path):
    """With logging configured the notice is an INFO record of the "sc_gym" logger (shown or not as
    configured); setting that logger to WARNING silences it."""
    base = "import logging, sys\nfrom sc_gym.env import warmup\n"
    out = _python(base + "logging.basicConfig(stream=sys.stdout, level=logging.INFO, format='%(levelname)s %(name)s %(message)s')\n"
                  "warmup.notice_if_cold()\n", tmp_path)
    assert out.stderr == "" and out.stdout.startswith("INFO sc_gym compiling the env core once")
    out = _python(base + "logging.basicConfig(stream=sys.stdout)\nwarmup.notice_if_cold()\n", tmp_path)
    assert out.stdout == out.stderr == ""  # the user's WARNING level
    out = _python(base + "logging.getLogger('sc_gym').setLevel(logging.WARNING)\nwarmup.notice_if_cold()\n", tmp_path)
    assert out.stdout == out.stderr == ""


def test_no_notice_on_a_warm_cache():
    """Once the env core is compiled (this process compiles or loads it), the cache check says warm,
    and a new process making, resetting and stepping the env prints nothing."""
    env = gym.make(sc_gym.ENV_ID_V1, tau_end=1.0)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert not warmup.core_cache_is_cold()
    cache = warmup.core_cache_dir()
    code = ("import gymnasium as gym, sc_gym\n"
            "from sc_gym.env import warmup\n"
            "cold = warmup.core_cache_is_cold()\n"
            "e = gym.make('SliderCrankImpact-v1', tau_end=1.0); e.reset(seed=0); e.step(e.action_space.sample())\n"
            "print(cold, warmup.core_cache_dir())\n")
    out = _python(code, os.environ.get("NUMBA_CACHE_DIR", ""))  # "": numba's default, next to the sources
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", cache]
    assert out.stderr == ""


def test_check_env_is_silent():
    """Gymnasium's and SB3's env checkers raise no warning on the made env."""
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(sc_gym.ENV_ID_V1, tau_end=1.0).unwrapped, skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3.check_env(gym.make(sc_gym.ENV_ID_V1, tau_end=1.0).unwrapped)


def test_warm_cache_runs_the_env_once():
    """``python -m sc_gym.apps.warmup`` (make install's last step): make + reset + step, then a line that says so."""
    code = "from sc_gym.apps.warmup import main; main(['--raw-only'])\n"
    env = gym.make(sc_gym.ENV_ID_V1, tau_end=1.0)
    env.reset(seed=0)
    env.step(env.action_space.sample())  # compiled or loaded: in the cache now
    out = _python(code, os.environ.get("NUMBA_CACHE_DIR", ""))
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("sc_gym: env core already cached in ")


def test_notice_when_a_step_specialization_compiles(monkeypatch, caplog):
    """A step specialization that the first cache check did not cover (a residual env's on a cache
    warmed by a raw env) gives the notice when numba starts compiling it (its compile event), once;
    compiles of other functions do not."""
    from numba.core import event

    from sc_gym.env.step import observe_envs, step_envs

    monkeypatch.setattr(warmup, "_noticed", False)
    caplog.set_level("INFO", logger="sc_gym")
    for disp in (observe_envs, step_envs, step_envs):
        data = {"dispatcher": disp, "args": (), "return_type": None}
        event.start_event("numba:compile", data=data)
        event.end_event("numba:compile", data=data)
    notes = [r.getMessage() for r in caplog.records if r.name == "sc_gym"]
    assert notes == [f"compiling the env core once, about {warmup.COLD_COMPILE_S} s; cached in {warmup.core_cache_dir()}"]
