"""Benchmark: rk4 ``simulate`` steps per second against Gymnasium's Acrobot-v1 (same process).

A "step" is one control interval dt = 0.02 tau of the output grid (1000 steps = the 20 tau of the
paper's Fig. 6 run: theta'(0) = 2, P at half stroke).  Acrobot-v1 is stepped with random actions
through ``gymnasium.make`` (its default wrappers included), resetting when an episode ends.
Both are measured after a warm-up, best of ``--repeat`` runs.  Targets (issue 2): >= 1.0x
Acrobot-v1 for impact none and gmb, >= 0.8x for cfm.

Also prints the reference integrator's wall time for fig3 and the memory of a 1000-step
Trajectory (its arrays, and the peak Python allocation while simulating).

Run: ``python bench/step_speed.py [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import gymnasium as gym
import numpy as np

import sc_gym

STEPS = 1000
DT = 0.02


def acrobot_steps_per_s(n=STEPS * 5, repeat=5):
    env = gym.make("Acrobot-v1")
    env.reset(seed=0)
    env.action_space.seed(0)
    best = 0.0
    for _ in range(repeat + 1):  # first round is warm-up
        t0 = time.perf_counter()
        for _ in range(n):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        best = max(best, n / (time.perf_counter() - t0))
    env.close()
    return best


def simulate_steps_per_s(model, impact, repeat=5):
    kw = dict(tau_end=STEPS * DT, dt=DT, q0=[0.0], dq0=[2.0], impact=impact, integrator="rk4")
    if impact != "none":
        kw.update(x_P0=0.30, side=-1)
    sc_gym.simulation.simulate(model, **kw)  # warm-up (compilation is cached on disk after the first run)
    best = 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        traj = sc_gym.simulation.simulate(model, **kw)
        best = max(best, STEPS / (time.perf_counter() - t0))
    assert len(traj.tau) == STEPS + 1
    if impact != "none":
        assert traj.impacts, "the benchmark run should contain an impact"
    return best


def trajectory_memory(model):
    kw = dict(tau_end=STEPS * DT, dt=DT, q0=[0.0], dq0=[2.0], impact="cfm", integrator="rk4", x_P0=0.30, side=-1)
    tracemalloc.start()
    traj = sc_gym.simulation.simulate(model, **kw)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    arrays = sum(v.nbytes for v in vars(traj).values() if isinstance(v, np.ndarray))
    arrays += sum(e.trace_tau.nbytes + e.trace_F.nbytes for e in traj.impacts)
    return arrays, peak


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    model = sc_gym.SliderCrankModel(sc_gym.load_rig())
    acro = acrobot_steps_per_s(repeat=args.repeat)
    print(f"Acrobot-v1 (gymnasium.make, random actions): {acro:10.0f} steps/s")
    targets = {"none": 1.0, "gmb": 1.0, "cfm": 0.8}
    ok = True
    for impact, target in targets.items():
        sps = simulate_steps_per_s(model, impact, repeat=args.repeat)
        ratio = sps / acro
        ok &= ratio >= target
        print(f"sc_gym rk4 simulate impact={impact:5s}: {sps:10.0f} steps/s  ratio {ratio:5.2f}x  "
              f"(target >= {target:.1f}x) {'ok' if ratio >= target else 'MISSED'}")
    t0 = time.perf_counter()
    sc_gym.simulation.simulate(model, scenario=sc_gym.load_scenario("fig3"))
    print(f"reference integrator (DOP853, rtol 1e-10), fig3 over 20 tau: {time.perf_counter() - t0:.3f} s wall")
    arrays, peak = trajectory_memory(model)
    print(f"1000-step Trajectory (cfm): arrays {arrays / 1024:.1f} KiB; peak Python allocation while simulating "
          f"{peak / 2**20:.2f} MiB")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
