"""Benchmark: the native vector face of ``SliderCrankImpact-v0`` (one compiled call for N envs).

Throughput in env-steps/s of ``gymnasium.make_vec("SliderCrankImpact-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` at N = 1, 16, 64, 256, 1024, with a zero action (raw:
no current) and under ``ResidualVectorWrapper(base="vsc_stabilizer")`` with a zero residual (the
lab task's full motion with its impacts), on 1 and 2 numba threads, against Acrobot-v1's single
env and against ``SyncVectorEnv`` of the single env (``vectorization_mode="sync"``) at the same N,
all in this process.  Then SB3 PPO training steps/s on the native face (``agents.vec_env``
adapter) against the sync one at n_envs = 16 and 64.  Writes a PNG of throughput against N.

Targets (issue 7): native at N = 256 >= 10x Acrobot-v1 (2 threads) and >= 10x SyncVectorEnv.

Run on a quiet machine (numba's OpenMP threads spin while they wait; other processes on the same
cores slow the parallel step down many times): ``python bench/vector_speed.py [--png PATH]``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numba
import numpy as np

import sc_gym
from sc_gym.wrappers import ResidualVectorWrapper, ResidualWrapper

SIZES = (1, 16, 64, 256, 1024)


def acrobot_steps_per_s(n=5000):
    env = gym.make("Acrobot-v1")
    env.reset(seed=0)
    env.action_space.seed(0)
    best = 0.0
    for r in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        if r:
            best = max(best, n / (time.perf_counter() - t0))
    return best


def make(mode, N, residual):
    if mode == "native":
        venv = gym.make_vec(sc_gym.ENV_ID, num_envs=N, vectorization_mode="vector_entry_point")
        return ResidualVectorWrapper(venv, base="vsc_stabilizer") if residual else venv
    wrappers = [lambda e: ResidualWrapper(e, base="vsc_stabilizer")] if residual else None
    return gym.make_vec(sc_gym.ENV_ID, num_envs=N, vectorization_mode="sync", wrappers=wrappers)


def env_steps_per_s(venv, N, budget_s=1.0):
    """Env-steps/s over about ``budget_s`` seconds of stepping (after a warm-up)."""
    venv.reset(seed=0)
    a = np.zeros((N, 1), np.float32)
    for _ in range(3):
        venv.step(a)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < budget_s or steps < 5:
        venv.step(a)
        steps += 1
    return N * steps / (time.perf_counter() - t0)


def ppo_steps_per_s(mode, n_envs, total=None):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.vec_env import Sb3VecEnv

    torch.set_num_threads(1)
    venv = VecMonitor(Sb3VecEnv(make(mode, n_envs, residual=True)))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=256, n_epochs=1, seed=0, verbose=0,
                policy_kwargs={"net_arch": [64, 64]})
    total = total or 4 * 64 * n_envs
    model.learn(64 * n_envs)  # warm-up
    t0 = time.perf_counter()
    model.learn(total)
    return total / (time.perf_counter() - t0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", default="docs/vector_speed.png")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--budget", type=float, default=1.0, help="seconds of stepping per measurement")
    ap.add_argument("--no-ppo", action="store_true")
    args = ap.parse_args(argv)
    acro = acrobot_steps_per_s()
    print(f"Acrobot-v1 single env: {acro:.0f} steps/s")
    res = {}
    for residual in (False, True):
        tag = "residual" if residual else "zero"
        for N in args.sizes:
            sync = env_steps_per_s(make("sync", N, residual), N, args.budget)
            res[("sync", tag, 1, N)] = sync
            for threads in (1, 2):
                numba.set_num_threads(threads)
                nat = env_steps_per_s(make("native", N, residual), N, args.budget)
                res[("native", tag, threads, N)] = nat
                print(f"{tag:8s} N={N:5d} threads={threads}: native {nat:9.0f} env-steps/s = {nat / acro:6.2f}x Acrobot, "
                      f"{nat / sync:6.1f}x SyncVectorEnv ({sync:.0f})", flush=True)
    numba.set_num_threads(2)
    if 256 in args.sizes:
        for tag in ("zero", "residual"):
            nat = res[("native", tag, 2, 256)]
            sync = res[("sync", tag, 1, 256)]
            print(f"targets at N=256 ({tag}): {nat / acro:.1f}x Acrobot-v1 (>= 10: {'ok' if nat >= 10 * acro else 'MISSED'}), "
                  f"{nat / sync:.1f}x SyncVectorEnv (>= 10: {'ok' if nat >= 10 * sync else 'MISSED'})")
    if not args.no_ppo:
        for n_envs in (16, 64):
            nat = ppo_steps_per_s("native", n_envs)
            sync = ppo_steps_per_s("sync", n_envs)
            print(f"PPO n_envs={n_envs}: native {nat:.0f} steps/s, sync {sync:.0f} steps/s ({nat / sync:.1f}x)", flush=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for (mode, tag, threads), style in {("native", "zero", 2): "o-", ("native", "zero", 1): "o--",
                                        ("native", "residual", 2): "s-", ("native", "residual", 1): "s--",
                                        ("sync", "zero", 1): "^:", ("sync", "residual", 1): "v:"}.items():
        ys = [res[(mode, tag, threads, N)] for N in args.sizes]
        label = f"{mode} {'zero action' if tag == 'zero' else 'residual vsc_stabilizer'}" + \
            (f", {threads} thread{'s' if threads > 1 else ''}" if mode == "native" else "")
        ax.loglog(args.sizes, ys, style, label=label)
    ax.axhline(acro, color="k", lw=0.8)
    ax.text(args.sizes[0], acro * 1.1, "Acrobot-v1 (single env)", fontsize=8)
    ax.set_xlabel("number of envs N")
    ax.set_ylabel("env-steps / s")
    ax.set_title("SliderCrankImpact-v0 lab task: vector throughput")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.png, dpi=120)
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
