"""Physics demo: the paper's free-motion runs (Fig. 3 and Fig. 6) on our rig.

Prints theta at tau = 5, 10, 20 and, per impact model, the impulse, the peak force and the contact
duration, for the reference integrator (DOP853) and the compiled rk4 path side by side.
Run it as ``sc-gym demo`` or ``python -m sc_gym.apps.demo``.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from sc_gym.apps.commands.parser import command_main
from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.params import load_rig, load_scenario
from sc_gym.simulation.simulate import simulate

SAMPLE_TAUS = (5.0, 10.0, 20.0)
#: one line for ``--help`` and the command tree
DESCRIPTION = "Physics demo: fig3 / fig6 numbers for every impact model"


def _theta_at(traj, taus=SAMPLE_TAUS):
    return [float(np.interp(t, traj.tau, traj.q[:, 0])) for t in taus]


def run_demo(integrators=("reference", "rk4")):
    """Rows of the demo table: (scenario, impact, integrator, theta(5,10,20), events, wall s)."""
    model = SliderCrankModel(load_rig())
    rows = []
    for name, impacts in (("fig3", ("none",)), ("fig6", ("none", "gmb", "cfm", "cfm_emc"))):
        sc = load_scenario(name)
        for impact in impacts:
            for integ in integrators:
                t0 = time.perf_counter()
                traj = simulate(model, scenario=sc, impact=impact, integrator=integ, hold="zoh")
                rows.append((name, impact, integ, _theta_at(traj), traj.impacts, time.perf_counter() - t0))
    return rows


def _event_cells(events) -> str:
    """Impulse, peak force and duration of the first impact (dashes without one)."""
    if not events:
        return f"{'-':>12s} {'-':>10s} {'-':>10s}"
    ev = events[0]
    pk = f"{ev.peak_force:10.1f}" if np.isfinite(ev.peak_force) else f"{'-':>10s}"
    return f"{ev.impulse:12.6f} {pk} {ev.delta_tau:10.3e}"


def print_demo(fast: bool = False) -> int:
    """Print the demo table (``fast``: rk4 only, no reference integrator); returns 0."""
    integrators = ("rk4",) if fast else ("reference", "rk4")
    print("sc-gym physics demo: free motion of the flexible slider-crank (U = 0), our rig, n_modes = 2")
    print("fig3: theta'(0) = 1; fig6: theta'(0) = 2 with P at half stroke on B's -x side (x_P0 = 0.30 m)\n")
    hdr = f"{'run':5s} {'impact':8s} {'integrator':10s} {'theta(5)':>10s} {'theta(10)':>10s} {'theta(20)':>10s}" \
          f" {'impulse N s':>12s} {'peak F N':>10s} {'dtau':>10s} {'wall s':>7s}"
    print(hdr)
    print("-" * len(hdr))
    for name, impact, integ, th, events, wall in run_demo(integrators):
        print(f"{name:5s} {impact:8s} {integ:10s} {th[0]:10.6f} {th[1]:10.6f} {th[2]:10.6f} {_event_cells(events)} "
              f"{wall:7.2f}")
    print("\ntheta in rad, tau = omega_1 t with omega_1 = %.3f rad/s; the first call includes numba compilation."
          % load_rig().omega_1)
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``sc-gym demo``."""
    parser.add_argument("--fast", action="store_true", help="rk4 only (skip the reference integrator)")


def run(args: argparse.Namespace) -> int:
    """``sc-gym demo``; returns the exit code."""
    return print_demo(fast=args.fast)


def main(argv=None) -> int:
    """``python -m sc_gym.apps.demo [--fast]``: a bad argument is one error line."""
    return command_main("sc-gym demo", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
