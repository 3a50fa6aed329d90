"""Size bounds of ``SliderCrankImpact-v0`` (docs/architecture.md, "Bad input"): an env's arguments are
checked against the memory and time they would take before anything of that size is allocated.

* An episode: ``tau_end / control_dt`` steps, each split into RK4 sub-steps of at most ``substep``.
  Its step grid (8 bytes a step, twice while it is built) must fit in the memory available, and one
  episode of one env must take at most :data:`MAX_EPISODE_SECONDS` on the compiled core (at its
  fastest, :data:`STEP_SECONDS` a step and :data:`SUBSTEP_SECONDS` a sub-step; the single env's
  Python loop adds about 70 us a step).
* The vector face's ``num_envs``: each env holds its rows of the core's tables (measured on a
  one-env core of the same spec), its RNG, its spaces' bounds and its step's outputs
  (:func:`env_bytes`); N of them must fit in the memory available.

A refusal is one ``ConfigError`` naming the argument, the estimate, what is available and the
largest (or smallest) value that fits.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sc_gym.physics.params import ConfigError

__all__ = ["available_memory", "format_bytes", "format_seconds", "episode_cost", "check_episode", "env_bytes", "check_num_envs", "MAX_EPISODE_SECONDS",
           "STEP_SECONDS", "SUBSTEP_SECONDS"]

#: the compiled core's fastest time of a step (observation, reward, termination) and of one RK4
#: sub-step of one env (measured: 6.4 us an env-step at one sub-step a step on the vector face)
STEP_SECONDS = 2e-6
SUBSTEP_SECONDS = 1e-6
#: the longest episode (of one env, on the compiled core) an env may be built for: the lab episode
#: takes about 10 ms
MAX_EPISODE_SECONDS = 60.0
#: an env's Python objects beside its core rows (its RNG, list entries, info masks), and the factor
#: over the one-env core's tables (a residual base's own states widen the rows; the step's copies)
ENV_PYTHON_BYTES = 4096
ENV_CORE_FACTOR = 1.5


def available_memory() -> int:
    """Bytes this process can still allocate: the smaller of MemAvailable and the cgroup's room
    (4 GiB where neither can be read)."""
    room = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                room.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            room.append(int(limit) - int(Path("/sys/fs/cgroup/memory.current").read_text()))
    except (OSError, ValueError):
        pass
    return min(room) if room else 4 * 1024 ** 3


def format_bytes(nbytes: float) -> str:
    """A byte count for a message: 3 significant digits in kB, MB, GB or TB."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes / 1e3:.3g} kB"


def format_seconds(seconds: float) -> str:
    """A duration for a message: 3 significant digits in s, min, h, days or years."""
    for unit, scale in (("years", 3.15e7), ("days", 86400), ("h", 3600), ("min", 60)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds:.3g} s"


def episode_cost(tau_end: float, control_dt: float, substep: float) -> tuple:
    """(steps, RK4 sub-steps, bytes of the step grid while it is built, seconds of one episode of
    one env at the compiled core's fastest) of an episode."""
    steps = _whole(tau_end / control_dt) + 1  # grid_of's intervals (a last shorter one at most)
    subs = steps * max(1, _whole(min(control_dt, tau_end) / substep, up=True))
    return steps, subs, 2 * 8 * (steps + 1), steps * STEP_SECONDS + subs * SUBSTEP_SECONDS


def _whole(ratio: float, up: bool = False) -> float:
    """floor (or ceil) of a ratio of intervals; past 2**53 (or inf) the ratio itself."""
    if not ratio < 2.0 ** 53:
        return ratio
    return math.ceil(ratio - 1e-9) if up else math.floor(ratio + 1e-9)


def _fits(tau_end, control_dt, substep, room) -> bool:
    _, _, nbytes, seconds = episode_cost(tau_end, control_dt, substep)
    return nbytes <= room and seconds <= MAX_EPISODE_SECONDS


def _bisect(ok, lo: float, hi: float) -> float:
    """(lo, hi) around the point where ``ok`` turns (ok(lo) true, ok(hi) false, monotone), on a log scale."""
    for _ in range(200):
        mid = math.exp(0.5 * (math.log(lo) + math.log(hi)))
        if not lo < mid < hi:
            break
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo, hi


def _rounded(v: float, up: bool) -> str:
    """``v`` to 4 significant digits, rounded up (a smallest value that fits) or down (a largest)."""
    e = 10.0 ** (math.floor(math.log10(v)) - 3)
    return f"{(math.ceil(v / e) if up else math.floor(v / e)) * e:.4g}"


def check_episode(tau_end: float, control_dt: float, substep: float, given: tuple) -> None:
    """Refuse an episode whose step grid does not fit in the memory available or whose run would
    exceed :data:`MAX_EPISODE_SECONDS`; the message names the first argument of ``given`` (those
    the caller set, of ``("control_dt", "tau_end", "substep")``) and what value of each fits."""
    room = available_memory()
    if _fits(tau_end, control_dt, substep, room):
        return
    steps, subs, nbytes, seconds = episode_cost(tau_end, control_dt, substep)
    values = {"control_dt": control_dt, "tau_end": tau_end, "substep": substep}
    names = [n for n in ("control_dt", "tau_end", "substep") if n in given] or ["control_dt", "tau_end"]
    fits, fixed = [], []
    for name in names:
        n_fits = len(fits)
        if name == "tau_end":
            lo = min(control_dt, tau_end)
            if _fits(lo, control_dt, substep, room):
                fits.append(f"tau_end <= {_rounded(_bisect(lambda t: _fits(t, control_dt, substep, room), lo, tau_end)[0], False)}")
        elif name == "control_dt":
            big = max(tau_end, control_dt)
            if _fits(tau_end, big, substep, room):
                d = _bisect(lambda d: not _fits(tau_end, d, substep, room), control_dt, big)[1]
                fits.append(f"control_dt >= {_rounded(d, True)}")
        else:
            if _fits(tau_end, control_dt, 1e300, room):
                h = _bisect(lambda h: not _fits(tau_end, control_dt, h, room), substep, max(control_dt, tau_end))[1]
                fits.append(f"substep >= {_rounded(h, True)}")
        if len(fits) > n_fits:
            fixed.append(name)
    name = (fixed or names)[0]
    raise ConfigError(
        f"{name} = {values[name]!r}: an episode of tau_end = {tau_end:g} at control_dt = {control_dt:g} is {steps:.3g} "
        f"steps ({subs:.3g} RK4 sub-steps of at most {substep:.3g}); its step grid needs {format_bytes(nbytes)} "
        f"({format_bytes(room)} available) and one episode at least {format_seconds(seconds)} on the compiled core (at most "
        f"{format_seconds(MAX_EPISODE_SECONDS)} allowed); " + (" or ".join(fits) + " fits" if fits else "no value of it fits"))


def env_bytes(core_spec) -> int:
    """Estimated bytes of one env of the vector face of ``core_spec``: its rows of the core's tables
    (measured on a one-env core) with :data:`ENV_CORE_FACTOR`, its Python objects, its spaces'
    bounds (float32 low and high, two bool masks) and its step's observation copy."""
    from sc_gym.env.core import EnvCore

    one = EnvCore(core_spec, 1)
    tables = sum(v.nbytes for v in vars(one).values() if isinstance(v, np.ndarray))
    n_obs = one.n_obs
    return int(ENV_CORE_FACTOR * tables) + ENV_PYTHON_BYTES + 10 * (n_obs + 1) + 4 * n_obs


def check_num_envs(num_envs: int, per_env: int) -> None:
    """Refuse ``num_envs`` envs of ``per_env`` bytes each when they do not fit in the memory available."""
    room = available_memory()
    need = num_envs * per_env
    if need <= room:
        return
    raise ConfigError(f"num_envs = {num_envs!r}: needs about {format_bytes(need)} ({format_bytes(per_env)} an env) and "
                      f"{format_bytes(room)} is available; at most num_envs = {room // per_env} fits")
