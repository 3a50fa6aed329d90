"""Record regression episodes of ``SliderCrankImpact-v0`` into ``env_regression_v0.npz``.

What it records
---------------
40 episodes of the ``lab`` scenario, ``gym.make("SliderCrankImpact-v0", task, impact, randomize)``,
each reset with ``seed=7`` (randomized plants are deterministic): task position/speed x impact
none/gmb/cfm/cfm_emc x randomize False/True x mode.  Mode ``raw`` is the bare env driven by
``a_k = clip(0.6 a_{k-1} + 0.4 U(-0.6, 0.6), -1, 1)`` (a_{-1} = 0, kept in float64, sent as float32
shape (1,)); such episodes may diverge and terminate early, as recorded.  Mode ``res_<base>`` is
``ResidualWrapper(env, base)`` (scale 2 A) with base vsc_stabilizer or lqr (position) or
vsc_speed (speed), driven alike with ``U(-0.5, 0.5)``.  Case i (order of ``meta["cases"]``) draws
from ``default_rng(1234 + i)``.  Case ``f"{task}-{impact}-{'rand'|'nom'}-{mode}"`` has keys
``f"{case}/{field}"`` (K steps taken)::

    actions (K,1) f32      the action given to step() (the residual action for res_*)
    obs (K+1,n_obs) f32    reset observation first; tau (K+1,) info["tau"]
    rewards (K,) f64, terminated, truncated (K,) bool
    terms (K,4) f64        info["reward_terms"] tracking, vibration, current, divergence (0 if absent)
    current, current_demand, axial_load_ratio, G_norm, tracking_error (K,) f64; contact (K,) bool
    y (K+1,2k+3), xc (K+1,m) f64   env.unwrapped._y, ._xc after reset and after every step
    impacts (M,6) f64      [step (0-based), tau_start, tau_end, impulse, peak_force, xi_dot_in]
    success () bool        final info["success"] (False if absent)

and ``meta``, a JSON string: cases, commit and dirty flag of the recorded code, command, versions.

How to rerun
------------
From the checkout whose code is to be recorded (``sc_gym`` and ``baselines`` are taken from
``sys.path``)::

    cd <checkout> && PYTHONPATH=<checkout> python <path>/make_env_regression.py [--out PATH]

``--out`` defaults to ``env_regression_v0.npz`` next to this script; ``--substep`` sets the env's RK4
sub-step (default: the env's own).  ``env_regression_v0.npz`` was recorded from the pure-Python env
before the compiled core (sub-step 0.005); ``env_regression_v0_default.npz`` by the compiled core at
its default sub-step (``--out tests/data/env_regression_v0_default.npz``).  The file is reloaded and
checked at the end and a table of the cases is printed.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import sc_gym
from sc_gym.env.wrappers import ResidualWrapper

TASKS = {"position": ("vsc_stabilizer", "lqr"), "speed": ("vsc_speed",)}
IMPACTS = ("none", "gmb", "cfm", "cfm_emc")
TERMS = ("tracking", "vibration", "current", "divergence")


def cases():
    """``(name, task, impact, randomize, base or None)`` in recording order."""
    out = []
    for task, bases in TASKS.items():
        for impact in IMPACTS:
            for rand in (False, True):
                for base in (None,) + bases:
                    mode = "raw" if base is None else f"res_{base}"
                    out.append((f"{task}-{impact}-{'rand' if rand else 'nom'}-{mode}", task, impact, rand, base))
    return out


def _y(core):
    """The plant's state vector [q, q', x_P, v_P, I] (tau units)."""
    return core.state_vector.copy() if hasattr(core, "state_vector") else core._y.copy()  # _y: before the core


def _xc(core):
    """The tracker's states, then the base controller's."""
    if hasattr(core, "state_vector"):
        return np.concatenate([core.reference_state, core.controller_state])
    return core._xc.copy()


def run_episode(index, task, impact, randomize, base, seed=7, substep=None):
    """Run one episode; return its arrays (keys without the case prefix)."""
    kw = {} if substep is None else {"substep": substep}
    env = gym.make(sc_gym.ENV_ID, task=task, impact=impact, randomize=randomize, **kw)
    if base is not None:
        env = ResidualWrapper(env, base=base)
    core = env.unwrapped
    rng = np.random.default_rng(1234 + index)
    amp = 0.6 if base is None else 0.5
    obs, info = env.reset(seed=seed)
    rec = {k: [] for k in ("actions", "rewards", "terminated", "truncated", "terms", "current", "current_demand",
                           "axial_load_ratio", "G_norm", "tracking_error", "contact", "impacts")}
    rec.update(obs=[obs], tau=[info["tau"]], y=[_y(core)], xc=[_xc(core)])
    a, k, done = 0.0, 0, False
    while not done:
        a = float(np.clip(0.6 * a + 0.4 * rng.uniform(-amp, amp), -1.0, 1.0))
        act = np.array([a], dtype=np.float32)
        obs, r, term, trunc, info = env.step(act)
        done = term or trunc
        rt = info["reward_terms"]
        for key, v in (("actions", act), ("rewards", r), ("terminated", term), ("truncated", trunc),
                       ("terms", [rt.get(t, 0.0) for t in TERMS]), ("current", info["current"]),
                       ("current_demand", info["current_demand"]), ("G_norm", info["G_norm"]),
                       ("axial_load_ratio", info["validity"]["axial_load_ratio"]),
                       ("tracking_error", info["tracking_error"]), ("contact", info["contact"]),
                       ("obs", obs), ("tau", info["tau"]), ("y", _y(core)), ("xc", _xc(core))):
            rec[key].append(v)
        rec["impacts"] += [[k, ev.tau_start, ev.tau_end, ev.impulse, ev.peak_force, ev.xi_dot_in]
                           for ev in info["impacts"]]
        k += 1
    env.close()
    dtypes = dict(actions=np.float32, obs=np.float32, terminated=bool, truncated=bool, contact=bool)
    out = {key: np.asarray(v, dtype=dtypes.get(key, np.float64)) for key, v in rec.items()}
    out["impacts"] = out["impacts"].reshape(-1, 6)
    out["success"] = np.asarray(bool(info.get("success", False)))
    return out


def git_info(path):
    def git(*args):
        return subprocess.run(["git", "-C", str(path), *args], capture_output=True, text=True).stdout.strip()
    return git("rev-parse", "HEAD"), bool(git("status", "--porcelain", "--untracked-files=no"))


def check(path, names, n_steps=1000):
    """Reload the file, check every case is there and complete, print a table."""
    with np.load(path) as f:
        meta = json.loads(str(f["meta"]))
        assert [c["name"] for c in meta["cases"]] == names
        print(f"{'case':44s} {'steps':>5s} {'term':>5s} {'return':>13s} {'impacts':>7s} {'success':>7s}")
        for name in names:
            d = {key: f[f"{name}/{key}"] for key in ("actions", "obs", "terminated", "rewards", "impacts",
                                                     "y", "xc", "tau", "success")}
            K = len(d["actions"])
            term = bool(d["terminated"].any())
            assert len(d["obs"]) == len(d["y"]) == len(d["xc"]) == len(d["tau"]) == K + 1, name
            assert term or K == n_steps, f"{name}: {K} steps without termination"
            print(f"{name:44s} {K:5d} {str(term):>5s} {d['rewards'].sum():13.4f} {len(d['impacts']):7d} "
                  f"{str(bool(d['success'])):>7s}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "env_regression_v0.npz")
    p.add_argument("--substep", type=float, default=None,
                   help="the env's RK4 sub-step (tau); default: the env's own (before the compiled core: 0.005)")
    args = p.parse_args(argv)
    root = Path(sc_gym.__file__).resolve().parent.parent
    commit, dirty = git_info(root)
    print(f"sc_gym from {sc_gym.__file__} (commit {commit}{', dirty' if dirty else ''})")
    todo = cases()
    data, t0 = {}, time.perf_counter()
    for i, (name, task, impact, rand, base) in enumerate(todo):
        for key, v in run_episode(i, task, impact, rand, base, substep=args.substep).items():
            data[f"{name}/{key}"] = v
    elapsed = time.perf_counter() - t0
    meta = dict(
        cases=[dict(name=n, index=i, task=t, impact=im, randomize=r, base=b, seed=7, rng_seed=1234 + i)
               for i, (n, t, im, r, b) in enumerate(todo)],
        commit=commit, dirty=dirty, sc_gym_file=str(Path(sc_gym.__file__).resolve()),
        command=f"cd {root} && PYTHONPATH={root} python {shlex.join([str(Path(__file__).resolve())] + sys.argv[1:])}",
        versions=dict(python=sys.version.split()[0], numpy=np.__version__, gymnasium=gym.__version__,
                      sc_gym=sc_gym.__version__),
        substep=args.substep, terms=list(TERMS), impacts_columns=["step", "tau_start", "tau_end", "impulse", "peak_force", "xi_dot_in"],
    )
    data["meta"] = np.asarray(json.dumps(meta))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **data)
    print(f"recorded {len(todo)} episodes in {elapsed:.1f} s -> {args.out} ({args.out.stat().st_size / 1e6:.2f} MB)")
    check(args.out, [c[0] for c in todo])


if __name__ == "__main__":
    main()
