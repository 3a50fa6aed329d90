"""Plant randomization of ``SliderCrankImpact-v0`` (docs/env.md), a part of its own.

At every reset with ``randomize`` on, the env's RNG draws (in this order) the rod's EI factor, m_B,
m_P, J, r_e, theta(0) and x_P0 within the scenario's ``randomize_ranges`` or
the defaults of ``configs/env.yaml`` (:data:`DEFAULT_RANDOMIZE_RANGES`): a number is a spread around the nominal value (relative +-
fraction for the rig's fields, absolute +- amount for theta0 (rad) and x_P0 (m)); a pair is an
absolute range [lo, hi].  Controllers and observation scales keep the nominal model.
"""

from __future__ import annotations

from typing import Any, Optional

from sc_gym.physics.params import ConfigError, Rig, Scenario, config_dir, read_yaml

__all__ = ["DEFAULT_RANDOMIZE_RANGES", "resolve_ranges", "draw_plant"]

def _default_ranges() -> dict:
    ranges = read_yaml(config_dir() / "env.yaml", "env settings").get("randomize")
    if not isinstance(ranges, dict):
        raise ConfigError(f"{config_dir() / 'env.yaml'}: section 'randomize' (the plant ranges) is missing")
    return ranges


#: docs/env.md defaults, from ``configs/env.yaml`` (section ``randomize``): relative (+-) spreads, or
#: absolute [lo, hi] ranges
DEFAULT_RANDOMIZE_RANGES = _default_ranges()


def resolve_ranges(randomize: Any, scenario: Scenario) -> Optional[dict]:
    """The ranges in force for the env argument ``randomize`` (False/None, True or a dict)."""
    if randomize is False or randomize is None:
        return None
    base = scenario.randomize_ranges or DEFAULT_RANDOMIZE_RANGES
    if randomize is True:
        return dict(base)
    if isinstance(randomize, dict):
        unknown = sorted(set(randomize) - set(DEFAULT_RANDOMIZE_RANGES))
        if unknown:
            raise ConfigError(f"randomize: unknown field(s) {unknown}; allowed {sorted(DEFAULT_RANDOMIZE_RANGES)}")
        return {**base, **randomize}
    raise ConfigError(f"randomize = {randomize!r}: must be True, False or a dict of ranges")


def _draw(rng, ranges: dict, name: str, nominal: float, relative: bool = True) -> float:
    spec = ranges.get(name)
    if spec is None:
        return nominal
    if isinstance(spec, (list, tuple)):
        return float(rng.uniform(float(spec[0]), float(spec[1])))
    spread = float(spec) * (abs(nominal) if relative else 1.0)
    return float(nominal + rng.uniform(-spread, spread))


def draw_plant(rng, ranges: Optional[dict], rig: Rig, scenario: Scenario):
    """``(rig, theta0 (rad), x_P0 (m) or None)`` of one episode: the nominal ones when ``ranges``
    is None, else one draw from ``rng`` (a ``numpy.random.Generator``)."""
    theta0, x_P0 = scenario.theta0, scenario.x_P0
    if ranges is None:
        return rig, theta0, x_P0
    EI_factor = _draw(rng, ranges, "EI", 1.0)
    rig = rig.replace(
        slider_mass=_draw(rng, ranges, "slider_mass", rig.slider_mass),
        free_slider_mass=_draw(rng, ranges, "free_slider_mass", rig.free_slider_mass),
        crank_inertia=_draw(rng, ranges, "crank_inertia", rig.crank_inertia),
        rod_youngs_modulus=rig.rod_youngs_modulus * EI_factor,
        restitution=_draw(rng, ranges, "restitution", rig.restitution),
    )
    theta0 = _draw(rng, ranges, "theta0", theta0, relative=False)
    if x_P0 is not None:
        x_P0 = _draw(rng, ranges, "x_P0", x_P0, relative=False)
    return rig, theta0, x_P0
