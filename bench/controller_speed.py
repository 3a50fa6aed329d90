"""Time one controller call (``current`` and ``derivative``) per baseline, in microseconds.

Target (issue 3): VSC+stabilizer ``current`` <= 20 us per call.  Run: ``python bench/controller_speed.py``.
"""

from __future__ import annotations

import sys
import timeit

import numpy as np

import baselines
import sc_gym


def main(number: int = 20000) -> int:
    model = sc_gym.SliderCrankModel(sc_gym.load_rig())
    rng = np.random.default_rng(0)
    print(f"{'controller':24s} {'current (us)':>13s} {'derivative (us)':>16s}")
    worst = {}
    for name in baselines.names():
        task = "position" if name in baselines.names("position") else "speed"
        sc = sc_gym.load_scenario("lab", task=task)
        ctrl = baselines.make(name, model, scenario=sc)
        q = np.array([4.0, 1e-4, -2e-5])
        dq = np.array([0.2, 1e-4, 1e-5])
        plant = sc_gym.PlantState(70.0, q, dq, 0.3, 0.0)  # past tau_t: the stabilizer is on
        xc = ctrl.initial_state(plant) + rng.normal(0, 1e-3, ctrl.n_states)
        ctrl.current(70.0, xc, plant)  # compile / warm up
        ctrl.derivative(70.0, xc, plant, 1.0)
        tc = min(timeit.repeat(lambda: ctrl.current(70.0, xc, plant), number=number, repeat=5)) / number * 1e6
        td = min(timeit.repeat(lambda: ctrl.derivative(70.0, xc, plant, 1.0), number=number, repeat=5)) / number * 1e6
        worst[name] = tc
        print(f"{name:24s} {tc:13.2f} {td:16.2f}")
    ok = worst["vsc_stabilizer"] <= 20.0
    print(f"vsc_stabilizer current: {worst['vsc_stabilizer']:.2f} us per call (target <= 20 us): "
          f"{'OK' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
