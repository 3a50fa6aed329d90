"""``python -m sc_gym.apps.warmup`` (``make install``'s last step): compile the env core into numba's
cache ahead of the first use (make + reset + step once, raw and under the default residual base), so
that a user's first env starts at once.  The cold-cache notice itself is :mod:`sc_gym.env.warmup`."""

from __future__ import annotations

import time

from sc_gym.env.warmup import core_cache_dir, core_cache_is_cold

__all__ = ["warm_cache", "main"]


def warm_cache(env_id: str = "SliderCrankImpact-v1", residual: bool = True) -> float:
    """Compile (or load) the env core: make, reset and step ``env_id`` once, raw, and with
    ``residual`` once more under ``ResidualWrapper(base="default")`` (the step's specialization for
    a compiled base law, which the shipped agents and ``sc-gym evaluate`` use).  Returns the time, s."""
    import gymnasium as gym

    import sc_gym  # noqa: F401 - registers the env ids

    from sc_gym.env.wrappers import ResidualWrapper

    t0 = time.perf_counter()
    makers = [lambda: gym.make(env_id)]
    if residual:
        makers.append(lambda: ResidualWrapper(gym.make(env_id), base="default"))
    for make in makers:
        env = make()
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()
    return time.perf_counter() - t0


def main(argv=None) -> None:
    import argparse

    p = argparse.ArgumentParser(prog="python -m sc_gym.apps.warmup",
                                description="Compile the env core into numba's cache (make + reset + step once).")
    p.add_argument("--env-id", default="SliderCrankImpact-v1")
    p.add_argument("--raw-only", action="store_true", help="skip the residual env's specialization")
    args = p.parse_args(argv)
    cold = core_cache_is_cold()
    dt = warm_cache(args.env_id, residual=not args.raw_only)
    print(f"sc_gym: env core {'compiled' if cold else 'already cached'} in {dt:.1f} s; cache: {core_cache_dir()}")


if __name__ == "__main__":
    main()
