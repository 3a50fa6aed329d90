"""Benchmark: PPO's training throughput on the native vector face beside the env-only rate.

For a shipped agent config (default ``configs/agents/ppo_position_distill.yaml``, the fine-tuning
of the distilled MPC; its network is the largest shipped), in this one process with one torch thread and one numba thread (set before the imports):

* ``learn``: env steps per second of wall time of ``model.learn(total_timesteps=N)`` with the
  config's own hyperparameters and training env (``agents.training.train.make_training_env``:
  the native vector env, ``VecMonitor``, ``VecNormalize``), no callbacks; the model is built first
  and the first rollout's compile time is paid in a warm-up ``learn`` of one rollout;
* ``env``: env steps per second of the same vector env (same ``n_envs``, residual base, obs
  normalization) stepped with zero actions through the SB3 interface, no learning;
* ``env raw``: the native vector env alone (``env.step`` of the Gymnasium vector face);
* ``learn, all infos``: ``learn`` on a second model and env whose SB3 adapter unbatches the env's
  whole info into per-env dicts every step (``Sb3VecEnv(info_keys=None)``, the training env before
  it passed ``info_keys=()``): the baseline of the ratio printed last.

This machine's speed drifts by tens of percent within minutes, so the two ``learn`` rates are
timed in alternation, ``--repeats`` times each, and their medians are printed.

The issue's target (issue 20) is ``learn`` >= 25 000 env steps/s with the shipped
hyperparameters.  Run: ``python bench/train_speed.py [--config PATH] [--steps N] [--n-envs K]
[--batch-size B]``;
``--n-envs`` and ``--batch-size`` override the config's (the rollout length ``n_steps`` is kept per
sub-env).
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "agents" / "ppo_position_distill.yaml"))
    ap.add_argument("--steps", type=int, default=65536, help="env steps timed in learn() (after a one-rollout warm-up)")
    ap.add_argument("--n-envs", type=int, default=None, help="override the config's n_envs")
    ap.add_argument("--batch-size", type=int, default=None, help="override the config's minibatch size")
    ap.add_argument("--n-steps", type=int, default=None, help="override the config's steps per sub-env per rollout")
    ap.add_argument("--repeats", type=int, default=3, help="alternating timings of each learn() (medians printed)")
    args = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from agents.agent import load_config
    from agents.training.train import build_model, make_training_env

    cfg = copy.deepcopy(load_config(args.config))
    if args.n_envs is not None:
        cfg["n_envs"] = int(args.n_envs)
    if args.batch_size is not None:
        cfg["hyperparameters"]["batch_size"] = int(args.batch_size)
    if args.n_steps is not None:
        cfg["hyperparameters"]["n_steps"] = int(args.n_steps)
    n_envs = int(cfg["n_envs"])
    rollout = n_envs * int(cfg["hyperparameters"]["n_steps"])
    steps = max(rollout, (args.steps // rollout) * rollout)

    def warmed_model(all_infos: bool, tb: str):
        """A fresh training env and model after a one-rollout warm-up; (the env, the model, the warm-up's seconds)."""
        env = make_training_env(cfg, seed=0)
        if all_infos:
            from agents.training.vec_env import Sb3VecEnv

            inner = env
            while not isinstance(inner, Sb3VecEnv):
                inner = inner.venv
            inner.info_keys = None
        model = build_model(cfg, env, seed=0, tb_dir=Path(tb))
        t0 = time.perf_counter()
        model.learn(total_timesteps=rollout)  # compile / first rollout, not timed
        return env, model, time.perf_counter() - t0

    def timed(model) -> float:
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps, reset_num_timesteps=False)
        return time.perf_counter() - t0

    with tempfile.TemporaryDirectory() as tb:
        env, model, warm = warmed_model(False, tb)
        full_env, full_model, _ = warmed_model(True, tb)
        lean_times, full_times = [], []
        for _ in range(max(1, args.repeats)):
            lean_times.append(timed(model))
            full_times.append(timed(full_model))
        learn_s, full_s = float(np.median(lean_times)), float(np.median(full_times))
        full_env.close()

        # the same SB3 vector env, zero actions, no learning
        env.reset()
        zero = np.zeros((n_envs,) + env.action_space.shape, dtype=np.float32)
        n = max(steps // n_envs, 1)
        t0 = time.perf_counter()
        for _ in range(n):
            env.step(zero)
        env_s = time.perf_counter() - t0

    from agents.agent import make_vec_env

    raw = make_vec_env(cfg, n_envs, cfg.get("vectorization_mode", "vector_entry_point"))
    raw.reset(seed=0)
    act = np.zeros((n_envs,) + raw.single_action_space.shape, dtype=np.float32)
    t0 = time.perf_counter()
    for _ in range(n):
        raw.step(act)
    raw_s = time.perf_counter() - t0
    raw.close()

    load = os.getloadavg()
    print(f"# bench/train_speed.py {Path(args.config).name}: n_envs {n_envs}, rollout {rollout}, "
          f"batch {cfg['hyperparameters'].get('batch_size')}, epochs {cfg['hyperparameters'].get('n_epochs')}; "
          f"1 torch thread, NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']}; load {load[0]:.2f}")
    print(f"warm-up learn (one rollout, compile included): {warm:.1f} s")
    print(f"learn    {steps / learn_s:10.0f} env steps/s  ({steps} steps in {learn_s:.1f} s; median of "
          + ", ".join(f"{steps / t:.0f}" for t in lean_times) + ")")
    print(f"env      {n * n_envs / env_s:10.0f} env steps/s  (SB3 VecEnv, zero actions)")
    print(f"env raw  {n * n_envs / raw_s:10.0f} env steps/s  (native vector face)")
    print(f"learn, all infos {steps / full_s:6.0f} env steps/s  (the adapter unbatching the env's info every step; "
          "median of " + ", ".join(f"{steps / t:.0f}" for t in full_times) + ")")
    print(f"learn / env = {steps / learn_s / (n * n_envs / env_s):.3f}; learn / learn with all infos = "
          f"{full_s / learn_s:.2f}; target (issue 20): learn >= 25000")


if __name__ == "__main__":
    main()
