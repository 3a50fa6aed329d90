"""agents.training.vec_env.Sb3VecEnv: SB3's same-step-autoreset VecEnv over a next-step-autoreset Gymnasium vector env."""

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import sc_gym
from agents.agent import load_config, make_env, make_vec_env
from sc_gym.apps.commands.train import main as train_main
from agents.training.vec_env import Sb3VecEnv, unbatch_info
from sc_gym import ConfigError

SEED = 11
TAU_ENDS = (2.0, 1.5, 2.5)  # 20, 15 and 25 steps: the envs' episodes end at different steps


def _same(a, b) -> bool:
    """Recursive equality of info values (dicts, lists, arrays, scalars, event objects)."""
    if isinstance(a, dict) or isinstance(b, dict):
        return isinstance(a, dict) and isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    try:
        return bool(a == b)
    except Exception:  # pragma: no cover
        return repr(a) == repr(b)


def _actions(k: int, n: int) -> np.ndarray:
    """A deterministic, non-constant action batch for step k (SB3's (n, 1) shape)."""
    return (0.6 * np.sin(0.7 * k + np.arange(n))[:, None]).astype(np.float32)


def _staggered_venv(**kw):
    return SyncVectorEnv([lambda t=t: gym.make(sc_gym.ENV_ID, tau_end=t, randomize=True, **kw) for t in TAU_ENDS])


def test_episode_ends_match_the_single_envs():
    """done, terminal_observation, the reset obs, rewards and infos equal three single envs' (same seeds)."""
    n, n_steps = len(TAU_ENDS), 60
    venv = Sb3VecEnv(_staggered_venv())
    venv.seed(SEED)
    obs = venv.reset()
    singles = [gym.make(sc_gym.ENV_ID, tau_end=t, randomize=True) for t in TAU_ENDS]
    ref = [e.reset(seed=SEED + i) for i, e in enumerate(singles)]
    for i in range(n):
        assert np.array_equal(obs[i], ref[i][0]) and _same(venv.reset_infos[i], ref[i][1])
    ends = [0] * n
    for k in range(n_steps):
        a = _actions(k, n)
        obs, rew, done, infos = venv.step(a)
        for i, env in enumerate(singles):
            o, r, term, trunc, info = env.step(a[i])
            assert rew[i] == np.float32(r)
            assert done[i] == (term or trunc)
            assert infos[i]["TimeLimit.truncated"] == (trunc and not term)
            extra = {"TimeLimit.truncated"} | ({"terminal_observation"} if done[i] else set())
            assert _same({k_: v for k_, v in infos[i].items() if k_ not in extra}, info)
            if done[i]:
                ends[i] += 1
                assert np.array_equal(infos[i]["terminal_observation"], o)  # the episode's last obs
                o, info0 = env.reset()  # the next episode (RNG continued, as the vector env's partial reset)
                assert _same(venv.reset_infos[i], info0)
            else:
                assert "terminal_observation" not in infos[i]
            assert np.array_equal(obs[i], o)  # the reset obs at an episode end, the step's obs otherwise
    # 60 steps: 3 episodes of 20, 4 of 15, 2 of 25 (+10 steps)
    assert ends == [3, 4, 2]
    venv.close()


def test_truncation_vs_termination_flags():
    """At tau_end the flag is TimeLimit.truncated; the adapter's step count per episode is the env's."""
    venv = Sb3VecEnv(gym.make_vec(sc_gym.ENV_ID, num_envs=2, vectorization_mode="sync", tau_end=2.0))
    venv.seed(0)
    venv.reset()
    for k in range(20):
        obs, rew, done, infos = venv.step(np.zeros((2, 1), np.float32))
        assert done.all() == (k == 19)
    assert all(i["TimeLimit.truncated"] and "success" in i for i in infos)
    assert np.array_equal(infos[0]["terminal_observation"][2], 1.0)  # tau_frac = 1 at the end
    assert np.all(obs[:, 2] == 0.0)  # tau_frac = 0: the new episodes
    venv.close()


def test_vecenv_api_by_hand():
    n = 3
    raw = gym.make_vec(sc_gym.ENV_ID, num_envs=n, vectorization_mode="sync", tau_end=2.0)
    venv = Sb3VecEnv(raw)
    assert venv.num_envs == n
    assert venv.observation_space == raw.single_observation_space and venv.action_space == raw.single_action_space
    assert venv.seed(5) == [5, 6, 7]
    obs = venv.reset()
    assert isinstance(obs, np.ndarray) and obs.shape == (n, *venv.observation_space.shape) and obs.dtype == np.float32
    assert len(venv.reset_infos) == n and all(isinstance(i, dict) for i in venv.reset_infos)
    assert [e.unwrapped.np_random_seed for e in raw.envs] == [5, 6, 7]
    acts = np.stack([venv.action_space.sample() for _ in range(n)])
    assert acts.shape == (n, 1)
    for _ in range(21):
        obs, rew, done, infos = venv.step(acts)
        assert obs.shape == (n, *venv.observation_space.shape) and obs.dtype == np.float32
        assert rew.shape == (n,) and rew.dtype == np.float32
        assert done.shape == (n,) and done.dtype == np.bool_
        assert isinstance(infos, list) and len(infos) == n and all(isinstance(i, dict) for i in infos)
        assert all(venv.observation_space.contains(o) for o in obs)
    assert venv.get_attr("task") == ["position"] * n and venv.get_attr("task", indices=1) == ["position"]
    assert venv.has_attr("current_limit") and not venv.has_attr("no_such_attribute")
    w_u = raw.envs[0].unwrapped.w_u
    venv.set_attr("w_u", 0.5, indices=[0])
    assert [e.unwrapped.w_u for e in raw.envs] == [0.5, w_u, w_u]
    venv.set_attr("w_u", w_u)
    assert [e.unwrapped.w_u for e in raw.envs] == [w_u] * n
    assert venv.env_method("c_max", 0.1) == [raw.envs[0].unwrapped.c_max(0.1)] * n
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * n
    assert venv.render_mode is None
    venv.close()


def test_unbatch_info_uses_the_masks():
    info = {"a": np.array([1.0, 0.0, 3.0]), "_a": np.array([True, False, True]),
            "ev": np.array([None, [1], None], dtype=object), "_ev": np.array([False, True, False]),
            "nested": {"x": np.array([1, 2, 3]), "_x": np.array([True, True, False])},
            "_nested": np.array([True, True, True]), "nomask": np.array([7, 8, 9])}
    out = unbatch_info(info, 3)
    assert out == [{"a": 1.0, "nested": {"x": 1}, "nomask": 7}, {"ev": [1], "nested": {"x": 2}, "nomask": 8},
                   {"a": 3.0, "nested": {}, "nomask": 9}]
    assert type(out[0]["a"]) is float and type(out[0]["nested"]["x"]) is int


def test_rejects_other_autoreset_modes():
    for mode in (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
        venv = SyncVectorEnv([lambda: gym.make(sc_gym.ENV_ID, tau_end=2.0)] * 2, autoreset_mode=mode)
        with pytest.raises(ValueError, match="NEXT_STEP"):
            Sb3VecEnv(venv)
        venv.close()


@pytest.mark.parametrize("mode", ["vector_entry_point", "sync"])
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_sb3_learns_on_the_adapter(algo, mode, tmp_path):
    from stable_baselines3 import PPO, SAC

    cfg = load_config(f"configs/agents/{algo}_position.yaml")
    venv = Sb3VecEnv(make_vec_env(cfg, 2, mode, tau_end=2.0))
    if algo == "ppo":
        model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=2, seed=0, device="cpu")
    else:
        model = SAC("MlpPolicy", venv, learning_starts=10, batch_size=16, seed=0, device="cpu")
    model.learn(64)
    assert model.num_timesteps == 64
    venv.close()


def test_make_vec_env_residual_sub_envs_are_make_env():
    """With sync vectorization every sub-env is the config's single env (ResidualWrapper included)."""
    cfg = load_config("configs/agents/sac_position.yaml")
    raw = make_vec_env(cfg, 2, "sync", tau_end=2.0)
    venv = Sb3VecEnv(raw)
    single = make_env(cfg, tau_end=2.0)
    assert all(type(e) is type(single) and e.scale == single.scale for e in raw.envs)
    venv.seed(4)
    obs = venv.reset()
    o, _ = single.reset(seed=5)
    assert np.array_equal(obs[1], o)
    a = np.array([[0.3], [-0.5]], np.float32)
    obs, rew, _, _ = venv.step(a)
    o, r, *_ = single.step(a[1])
    assert np.array_equal(obs[1], o) and rew[1] == np.float32(r)
    venv.close()
    with pytest.raises(ConfigError, match="vectorization_mode"):
        make_vec_env(cfg, 2, "threads")


def test_native_face_through_the_adapter_equals_the_sync_one():
    """The adapter over the native vector face (ResidualVectorWrapper) gives what it gives over
    SyncVectorEnv of the config's single env: obs, rewards, dones, terminal observations."""
    cfg = load_config("configs/agents/sac_position.yaml")
    native = Sb3VecEnv(make_vec_env(cfg, 3, "vector_entry_point", tau_end=1.5))
    sync = Sb3VecEnv(make_vec_env(cfg, 3, "sync", tau_end=1.5))
    native.seed(7)
    sync.seed(7)
    assert np.array_equal(native.reset(), sync.reset())
    n_done = 0
    for k in range(40):
        a = _actions(k, 3)
        o1, r1, d1, i1 = native.step(a)
        o2, r2, d2, i2 = sync.step(a)
        np.testing.assert_allclose(o1, o2, rtol=0, atol=2e-7)
        np.testing.assert_allclose(r1, r2, rtol=1e-6)
        assert np.array_equal(d1, d2)
        for i in np.flatnonzero(d1):
            np.testing.assert_allclose(i1[i]["terminal_observation"], i2[i]["terminal_observation"], atol=2e-7)
            n_done += 1
    assert n_done == 3 * 2  # 15-step episodes: two ends per env in 40 steps
    native.close()
    sync.close()


def _tiny_cfg(tmp_path, algo: str, **extra) -> str:
    cfg = load_config(f"configs/agents/{algo}_position.yaml")
    cfg["name"] = f"tiny_vec_{algo}"
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "tau_end": 2.0}
    cfg["total_timesteps"] = 64
    hp = {"ppo": {"n_steps": 16, "batch_size": 16, "n_epochs": 2}, "sac": {"learning_starts": 10, "batch_size": 16}}
    cfg["hyperparameters"] = {**cfg["hyperparameters"], **hp[algo]}
    cfg["eval"] = {"freq": 32, "episodes": 1}
    cfg["checkpoint_freq"] = 32
    cfg.update({"n_envs": 2, "vectorization_mode": "sync", **extra})
    p = tmp_path / f"{algo}.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return str(p)


@pytest.mark.filterwarnings("ignore:Training and eval env are not of the same type")
@pytest.mark.parametrize("algo, mode", [("sac", "sync"), ("ppo", "sync"), ("ppo", "vector_entry_point")])
def test_train_with_n_envs(algo, mode, tmp_path):
    p = _tiny_cfg(tmp_path, algo, vectorization_mode=mode)
    assert train_main(["--algo", algo, "--config", p, "--seed", "2", "--out", str(tmp_path), "--no-progress"]) == 0
    run = tmp_path / f"tiny_vec_{algo}_seed2"
    assert (run / "model.zip").is_file()
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["n_envs"] == 2 and cfg["vectorization_mode"] == mode and cfg["seed"] == 2
    # checkpoint_freq / eval.freq are env steps: 64 steps of 2 envs -> 2 of each (and validation at the start)
    assert sorted(x.name for x in (run / "checkpoints").glob("model_*_steps.zip")) == ["model_32_steps.zip",
                                                                                      "model_64_steps.zip"]
    from agents.training.validation import read_curve

    assert list(read_curve(run)[:, 0]) == [0, 32, 64]  # the start, then every 32 env steps
    assert any((run / "tb").iterdir())


def test_bad_n_envs_is_a_config_error(tmp_path):
    for bad in (0, 1.5, "2"):
        with pytest.raises(ConfigError, match="n_envs"):
            load_config(_tiny_cfg(tmp_path, "sac", n_envs=bad))
    with pytest.raises(ConfigError, match="vectorization_mode"):
        load_config(_tiny_cfg(tmp_path, "sac", vectorization_mode="threads"))


def test_render_tiles_the_sub_envs_frames():
    venv = Sb3VecEnv(gym.make_vec(sc_gym.ENV_ID, num_envs=2, vectorization_mode="sync", tau_end=2.0,
                                  render_mode="rgb_array"))
    venv.reset()
    frames = venv.get_images()
    assert len(frames) == 2 and frames[0].ndim == 3
    img = venv.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.size >= 2 * frames[0].size
    venv.close()


def test_info_keys_keep_only_what_sb3_reads_and_learning_is_unchanged():
    """``info_keys=()`` (the training env's): the per-env infos carry only ``TimeLimit.truncated``
    and, at an episode's end, ``terminal_observation``, equal to the full adapter's; a named key
    is carried as the full adapter carries it; PPO learns bit for bit the same parameters."""
    import torch
    from stable_baselines3 import PPO

    cfg = load_config("configs/agents/ppo_position.yaml")

    def adapter(keys):
        venv = Sb3VecEnv(make_vec_env(cfg, 3, "vector_entry_point", tau_end=1.5), info_keys=keys)
        venv.seed(7)
        return venv

    full, lean, one = adapter(None), adapter(()), adapter(["n_impacts"])
    assert _same(full.reset(), lean.reset()) and _same(lean.reset_infos, [{}, {}, {}])
    one.reset()
    n_done = 0
    for k in range(40):
        a = _actions(k, 3)
        (o1, r1, d1, i1), (o2, r2, d2, i2), (_, _, _, i3) = full.step(a), lean.step(a), one.step(a)
        assert _same((o1, r1, d1), (o2, r2, d2))
        for f, l, n in zip(i1, i2, i3):
            assert set(l) == {"TimeLimit.truncated"} | ({"terminal_observation"} & set(f))
            assert all(_same(l[key], f[key]) for key in l)
            assert set(n) == set(l) | {"n_impacts"} and n["n_impacts"] == f["n_impacts"]
        n_done += int(d1.sum())
    assert n_done == 3 * 2 and len(i1[0]) > 5  # the full infos carry the env's keys
    with pytest.raises(TypeError, match="info_keys = 'n_impacts': must be a sequence of info key names"):
        Sb3VecEnv(make_vec_env(cfg, 1, "vector_entry_point"), info_keys="n_impacts")

    def learned(keys):
        torch.manual_seed(0)
        model = PPO("MlpPolicy", adapter(keys), n_steps=16, batch_size=24, n_epochs=2, seed=0, device="cpu")
        model.learn(96)
        return [p.detach().numpy().copy() for p in model.policy.parameters()]

    for a, b in zip(learned(None), learned(())):
        np.testing.assert_array_equal(a, b)
