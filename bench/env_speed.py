"""Benchmark: the single env ``SliderCrankImpact-v0`` against Gymnasium's Acrobot-v1 (same process).

Both are made with ``gymnasium.make`` (default wrappers included) and stepped for whole episodes
with random actions from a seeded RNG (Acrobot: ``action_space.sample()``), resetting at each
episode end; best of ``--repeat`` rounds after a warm-up, each round timing Acrobot-v1 and every
env in turn (the machine's speed drifts by up to 2-3x over minutes, so each ratio's baseline is
measured next to it and the best rounds of both are compared, as ``timeit`` does).  The sliding-crank env runs the default
``lab`` task (impact cfm, 1000 steps of 0.1 tau) raw (the action is the current) and under
``ResidualWrapper(base="vsc_stabilizer")`` with a small random residual (the base controller's
compiled law inside the core).  Also a Python base controller (the slow path: a controller
object without a compiled law, here ``vsc_shaped``) for reference.

Targets (issue 7): raw >= 1.0x Acrobot-v1, residual >= 0.7x.

Run: ``python bench/env_speed.py [--repeat 8] [--episodes 2]``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import sc_gym
from sc_gym.env.wrappers import ResidualWrapper


def steps_per_s(env, act, n_steps):
    """Steps/s over ``n_steps`` steps from where the env is (reset at each episode end)."""
    t0 = time.perf_counter()
    for _ in range(n_steps):
        _, _, term, trunc, _ = env.step(act())
        if term or trunc:
            env.reset()
    return n_steps / (time.perf_counter() - t0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=8)
    ap.add_argument("--episodes", type=int, default=2, help="lab episodes (1000 steps each) per round")
    args = ap.parse_args(argv)
    n = 1000 * args.episodes
    acro_env = gym.make("Acrobot-v1")
    acro_env.action_space.seed(0)
    rng = np.random.default_rng(0)
    rows = [
        ("raw (action = current)", gym.make(sc_gym.ENV_ID), lambda: rng.uniform(-0.05, 0.05, 1).astype(np.float32),
         1.0),
        ("residual on vsc_stabilizer", ResidualWrapper(gym.make(sc_gym.ENV_ID), base="vsc_stabilizer"),
         lambda: rng.uniform(-0.5, 0.5, 1).astype(np.float32), 0.7),
        ("residual on vsc_shaped (Python base)", ResidualWrapper(gym.make(sc_gym.ENV_ID), base="vsc_shaped"),
         lambda: rng.uniform(-0.5, 0.5, 1).astype(np.float32), None),
    ]
    envs = [("acrobot", acro_env, acro_env.action_space.sample)] + [(label, env, act) for label, env, act, _ in rows]
    for _, env, _ in envs:
        env.reset(seed=0)
    best = {}
    for r in range(args.repeat + 1):  # round 0: warm-up
        for label, env, act in envs:
            # the Python base is about 10x slower: a tenth of the steps
            sps = steps_per_s(env, act, n if "Python" not in label else n // 10)
            if r:
                best[label] = max(best.get(label, 0.0), sps)
    for _, env, _ in envs:
        env.close()
    acro = best["acrobot"]
    print(f"Acrobot-v1 (gymnasium.make, random actions): {acro:9.0f} steps/s")
    ok = True
    for label, _, _, target in rows:
        sps = best[label]
        ratio = sps / acro
        verdict = "" if target is None else f"(target >= {target:.1f}x) {'ok' if ratio >= target else 'MISSED'}"
        ok &= target is None or ratio >= target
        print(f"SliderCrankImpact-v0 {label:38s}: {sps:9.0f} steps/s  {ratio:5.2f}x  {verdict}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
