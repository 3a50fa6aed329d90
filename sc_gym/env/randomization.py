"""Plant randomization of ``SliderCrankImpact-v0`` (docs/env.md), a part of its own.

At every reset with ``randomize`` on, the env's RNG draws (in this order) the rod's EI factor, m_B,
m_P, J, r_e, theta(0) and x_P0 within the scenario's ``randomize_ranges`` or
the defaults of ``configs/env.yaml`` (:data:`DEFAULT_RANDOMIZE_RANGES`): a number is a spread around the nominal value (relative +-
fraction for the rig's fields, absolute +- amount for theta0 (rad) and x_P0 (m)); a pair is an
absolute range [lo, hi].  Controllers and observation scales keep the nominal model.
"""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np

from sc_gym.physics.params import ConfigError, Rig, Scenario, config_dir, read_yaml

__all__ = ["DEFAULT_RANDOMIZE_RANGES", "resolve_ranges", "check_ranges", "draw_plant", "shown"]

def shown(value, limit: int = 120) -> str:
    """``repr(value)`` on one line (an array's rows joined), cut at ``limit`` characters: a value
    as an error message names it."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _default_ranges() -> dict:
    ranges = read_yaml(config_dir() / "env.yaml", "env settings").get("randomize")
    if not isinstance(ranges, dict):
        raise ConfigError(f"{config_dir() / 'env.yaml'}: section 'randomize' (the plant ranges) is missing")
    return ranges


#: docs/env.md defaults, from ``configs/env.yaml`` (section ``randomize``): relative (+-) spreads, or
#: absolute [lo, hi] ranges
DEFAULT_RANDOMIZE_RANGES = _default_ranges()


#: the ranges' fields: the rig field each one draws (EI: a factor on the Young modulus) and whether
#: a plain number is a relative spread (else an absolute +- amount)
_FIELDS = {"slider_mass": ("slider_mass", True), "free_slider_mass": ("free_slider_mass", True),
           "crank_inertia": ("crank_inertia", True), "EI": ("rod_youngs_modulus", True),
           "restitution": ("restitution", True), "theta0": (None, False), "x_P0": (None, False)}


def resolve_ranges(randomize: Any, scenario: Scenario, rig: Optional[Rig] = None, start=None) -> Optional[dict]:
    """The ranges in force for the env argument ``randomize`` (False/None, True or a dict), each
    checked at once (:func:`check_ranges`, with ``rig`` given) so that no later reset can fail on them."""
    if randomize is False or randomize is None:
        return None
    base = scenario.randomize_ranges or DEFAULT_RANDOMIZE_RANGES
    if randomize is True:
        ranges, given = dict(base), {}
    elif isinstance(randomize, dict):
        unknown = sorted(map(shown, set(randomize) - set(DEFAULT_RANDOMIZE_RANGES)))
        if unknown:
            raise ConfigError(f"randomize: unknown field(s) {', '.join(unknown)}; allowed {sorted(DEFAULT_RANDOMIZE_RANGES)}")
        ranges, given = {**base, **randomize}, randomize
    else:
        raise ConfigError(f"randomize = {shown(randomize)}: must be True, False or a dict of ranges")
    if rig is not None:
        check_ranges(ranges, rig, scenario, given, start)
    return ranges


def _label(name: str, scenario: Scenario, given: dict) -> str:
    return f"randomize[{name!r}]" if name in given or scenario.randomize_ranges is None else \
        f"scenario '{scenario.name}' randomize_ranges[{name!r}]"


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _interval(spec, nominal: float, relative: bool, label: str) -> tuple:
    """[lo, hi] a field's draws lie in, or ConfigError naming it (its value and what is allowed)."""
    kind = "a relative spread in [0, 1)" if relative else "an absolute spread >= 0"
    allowed = f"must be {kind}, a pair [lo, hi] of finite numbers with lo <= hi, or null"
    if _is_number(spec):
        x = float(spec)
        if not (math.isfinite(x) and x >= 0 and (x < 1 if relative else math.isfinite(2 * x + abs(nominal)))):
            raise ConfigError(f"{label} = {shown(spec)}: {allowed}" +
                              (" (a spread >= 1 can draw a value <= 0)" if relative and x >= 1 else ""))
        d = x * (abs(nominal) if relative else 1.0)
        return nominal - d, nominal + d
    if isinstance(spec, (list, tuple)) and len(spec) == 2 and all(_is_number(v) for v in spec):
        lo, hi = float(spec[0]), float(spec[1])
        if math.isfinite(lo) and math.isfinite(hi) and lo <= hi and math.isfinite(hi - lo):
            return lo, hi
        if lo > hi:
            allowed += f" (here lo = {lo!r} > hi = {hi!r})"
    raise ConfigError(f"{label} = {shown(spec)}: {allowed}")


def _x_B_extremes(model, lo: float, hi: float) -> tuple:
    """(min, max) of the undeflected slider position x_B over crank angles [lo, hi] (eq. 48; its
    extremes are at the ends and at the multiples of pi)."""
    if hi - lo >= 2 * math.pi:  # a whole turn: both extremes
        return model.x_B([math.pi]), model.x_B([0.0])
    k0 = math.ceil(lo / math.pi)
    ths = [lo, hi] + [k * math.pi for k in range(k0, k0 + 3) if k * math.pi <= hi]
    xs = [model.x_B([t]) for t in ths]
    return min(xs), max(xs)


def check_ranges(ranges: dict, rig: Rig, scenario: Scenario, given: Optional[dict] = None, start=None) -> None:
    """Every field of ``ranges`` is null, a spread or a pair (:func:`_interval`); each end of every
    rig field's range is a valid rig (a mass stays > 0, r_e in (0, 1]); and with ``start = (model,
    side)`` (an impact model on) no draw of theta(0) and x_P0 puts P inside B.  ConfigError names
    the field, its value and what is allowed."""
    given = given or {}
    unknown = sorted(map(shown, set(ranges) - set(_FIELDS)))
    if unknown:
        raise ConfigError(f"scenario '{scenario.name}' randomize_ranges: unknown field(s) {', '.join(unknown)}; "
                          f"allowed {sorted(_FIELDS)}")
    spans = {}
    for name, spec in ranges.items():
        if spec is None:
            continue
        field, relative = _FIELDS[name]
        nominal = {"EI": 1.0, "theta0": scenario.theta0, "x_P0": scenario.x_P0}.get(name)
        if nominal is None and field is not None:
            nominal = float(getattr(rig, field))
        if nominal is None:  # x_P0 without a free slider: never drawn
            continue
        label = _label(name, scenario, given)
        lo, hi = spans[name] = _interval(spec, nominal, relative, label)
        if field is None:
            continue
        scale = rig.rod_youngs_modulus if name == "EI" else 1.0
        for end in (lo, hi):
            try:
                rig.replace(**{field: end * scale})
            except ConfigError as err:
                raise ConfigError(f"{label} = {shown(spec)}: draws {name} = {end:.6g}, which the rig refuses ({err})") from None
    if start is not None and scenario.x_P0 is not None:
        model, side = start
        th = spans.get("theta0", (scenario.theta0, scenario.theta0))
        xp = spans.get("x_P0", (scenario.x_P0, scenario.x_P0))
        xb_lo, xb_hi = _x_B_extremes(model, *th)
        worst = xb_hi - xp[0] if side > 0 else xp[1] - xb_lo
        if worst > 0:
            names = [n for n in ("theta0", "x_P0") if n in spans]
            raise ConfigError(
                f"{' and '.join(_label(n, scenario, given) + ' = ' + shown(ranges[n]) for n in names)}: can start P "
                f"inside B (x_P0 in [{xp[0]:.6g}, {xp[1]:.6g}] m, x_B(0) in [{xb_lo:.6g}, {xb_hi:.6g}] m, side = "
                f"{side:+d}, up to {worst:.3g} m of penetration); P must start on its side of B for every draw")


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
