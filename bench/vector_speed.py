"""Benchmark: the native vector face of ``SliderCrankImpact-v0`` (one compiled call for N envs).

Throughput in env-steps/s of ``gymnasium.make_vec("SliderCrankImpact-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` at N = 1, 16, 64, 256, 1024, with a zero action (raw:
no current) and under ``ResidualVectorWrapper(base="vsc_stabilizer")`` with a zero residual (the
lab task's full motion with its impacts), on 1 and 2 numba threads, against Acrobot-v1's single
env and against ``SyncVectorEnv`` of the single env (``vectorization_mode="sync"``) at the same N,
all in this process.  Then SB3 PPO training steps/s on the native face (``agents.training.vec_env``
adapter) against the sync one at n_envs = 16 and 64.  Writes a PNG of throughput against N.

Targets (issue 7): native at N = 256 >= 10x Acrobot-v1 (2 threads) and >= 10x SyncVectorEnv.

The envs of each face are first staggered evenly over the 1000-step episode (env i reset after
i 1000 / N steps), so every timed stretch averages over all parts of the episode, as a long
training run does (the motion and impacts of its first ~150 steps cost about 1.5x the hold's
steps).  Timing noise: on a shared (virtual) machine the speed of the same code drifts by up to 2-3x over
minutes.  So each figure is the best of ``--rounds`` rounds; a round visits every (action, N)
cell and times Acrobot-v1, SyncVectorEnv and the native face on 1 and 2 threads in turn, so the
ratios of a cell come from baselines measured next to it (best of the same rounds), as
``timeit`` takes the best of its repeats.  ``--load K`` adds a run of the N = 256 residual cell
with K busy-looping processes on the same cores.

Run: ``python bench/vector_speed.py [--png PATH] [--rounds 5] [--load 2]``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numba
import numpy as np

import sc_gym
from sc_gym.env.wrappers import ResidualVectorWrapper, ResidualWrapper

SIZES = (1, 16, 64, 256, 1024)
#: steps of a lab episode (1000 control steps of 0.1 tau): the motion and the impacts come in its
#: first ~150 steps, which cost about 1.5x a step of the hold that follows
EPISODE_STEPS = 1000


def acrobot_steps_per_s(n=5000, rounds=3):
    """Acrobot-v1's single env (``gymnasium.make``, random actions): best of ``rounds - 1`` rounds
    after a warm-up round."""
    env = gym.make("Acrobot-v1")
    env.reset(seed=0)
    env.action_space.seed(0)
    best = 0.0
    for r in range(rounds):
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


def stagger(venv, N, n_steps=EPISODE_STEPS):
    """Spread the envs' phases evenly over the episode: from ``reset(seed=0)``, env i is reset
    again after i n_steps / N steps (``reset_mask``), so that any later stretch of steps
    averages over every part of the episode, as a long training run does."""
    a = np.zeros((N, 1), np.float32)
    venv.reset(seed=0)
    offsets = (np.arange(N) * n_steps) // N
    for j in range(1, n_steps):
        mask = offsets == j
        if mask.any():
            venv.reset(options={"reset_mask": mask})
        venv.step(a)


def env_steps_per_s(venv, N, budget_s=1.0):
    """Env-steps/s over about ``budget_s`` seconds of stepping on from where the (staggered)
    envs are; autoresets included."""
    a = np.zeros((N, 1), np.float32)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < budget_s or steps < 5:
        venv.step(a)
        steps += 1
    return N * steps / (time.perf_counter() - t0)


def ppo_steps_per_s(mode, n_envs, total=None):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.training.vec_env import Sb3VecEnv

    torch.set_num_threads(1)
    venv = VecMonitor(Sb3VecEnv(make(mode, n_envs, residual=True)))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=256, n_epochs=1, seed=0, verbose=0,
                policy_kwargs={"net_arch": [64, 64]})
    total = total or 4 * 64 * n_envs
    model.learn(64 * n_envs)  # warm-up
    t0 = time.perf_counter()
    model.learn(total)
    return total / (time.perf_counter() - t0)


def measure_cells(cells, budget, rounds):
    """Best env-steps/s of each (N, residual) cell over ``rounds`` rounds that visit every cell in
    turn (so each cell's rounds spread over the whole run): Acrobot-v1, SyncVectorEnv, native on
    1 and 2 threads (keys "acrobot", "sync", 1, 2)."""
    envs = {}
    for N, residual in cells:
        envs[(N, residual)] = (make("sync", N, residual), make("native", N, residual))
        for venv in envs[(N, residual)]:  # also compiles or loads the cache before any timing
            stagger(venv, N)
    best = {cell: {} for cell in cells}
    for _ in range(rounds):
        for (N, residual), (sync_env, native_env) in envs.items():
            figures = {"acrobot": acrobot_steps_per_s(2000, 2), "sync": env_steps_per_s(sync_env, N, budget)}
            for threads in (1, 2):
                numba.set_num_threads(threads)
                figures[threads] = env_steps_per_s(native_env, N, budget)
            numba.set_num_threads(2)
            b = best[(N, residual)]
            for key, v in figures.items():
                b[key] = max(b.get(key, 0.0), v)
    for pair in envs.values():
        for venv in pair:
            venv.close()
    return best


def busy_loop():  # a process that keeps one core busy (the --load run)
    while True:
        pass


def under_load(k, budget, rounds):
    """The N = 256 residual cell on 2 threads, quiet and with k busy-looping processes."""
    import multiprocessing as mp

    venv = make("native", 256, True)
    numba.set_num_threads(2)
    stagger(venv, 256)
    quiet = max(env_steps_per_s(venv, 256, budget) for _ in range(rounds))
    procs = [mp.get_context("spawn").Process(target=busy_loop, daemon=True) for _ in range(k)]
    for p in procs:
        p.start()
    time.sleep(1.0)
    try:
        loaded = max(env_steps_per_s(venv, 256, budget) for _ in range(rounds))
    finally:
        for p in procs:
            p.terminate()
    venv.close()
    return quiet, loaded


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", default="docs/vector_speed.png")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--budget", type=float, default=0.5, help="seconds of stepping per measurement")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds per cell (best of them)")
    ap.add_argument("--load", type=int, default=0, help="busy processes of the extra under-load run (0: none)")
    ap.add_argument("--no-ppo", action="store_true")
    args = ap.parse_args(argv)
    res = {}
    cells = [(N, residual) for residual in (False, True) for N in args.sizes]
    best = measure_cells(cells, args.budget, args.rounds)
    for N, residual in cells:
        tag = "residual" if residual else "zero"
        b = best[(N, residual)]
        acro, sync = b["acrobot"], b["sync"]
        res[("acrobot", tag, N)] = acro
        res[("sync", tag, 1, N)] = sync
        for threads in (1, 2):
            nat = b[threads]
            res[("native", tag, threads, N)] = nat
            print(f"{tag:8s} N={N:5d} threads={threads}: native {nat:9.0f} env-steps/s = {nat / acro:6.2f}x Acrobot "
                  f"({acro:.0f}), {nat / sync:6.1f}x SyncVectorEnv ({sync:.0f})", flush=True)
    if 256 in args.sizes:
        for tag in ("zero", "residual"):
            nat, sync, acro = res[("native", tag, 2, 256)], res[("sync", tag, 1, 256)], res[("acrobot", tag, 256)]
            print(f"targets at N=256 ({tag}): {nat / acro:.1f}x Acrobot-v1 (>= 10: {'ok' if nat >= 10 * acro else 'MISSED'}), "
                  f"{nat / sync:.1f}x SyncVectorEnv (>= 10: {'ok' if nat >= 10 * sync else 'MISSED'})")
    if args.load:
        quiet, loaded = under_load(args.load, args.budget, args.rounds)
        print(f"N=256 residual, 2 threads: {quiet:.0f} env-steps/s quiet, {loaded:.0f} with {args.load} busy "
              f"processes ({loaded / quiet:.2f}x)", flush=True)
    if not args.no_ppo:
        for n_envs in (16, 64):
            nat = max(ppo_steps_per_s("native", n_envs) for _ in range(2))
            sync = max(ppo_steps_per_s("sync", n_envs) for _ in range(2))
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
    acro = max(v for k, v in res.items() if k[0] == "acrobot")
    ax.axhline(acro, color="k", lw=0.8)
    ax.text(args.sizes[0], acro * 1.1, "Acrobot-v1 (single env, best of the run)", fontsize=8)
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
