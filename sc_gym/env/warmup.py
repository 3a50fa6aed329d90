"""The env core's first compile: a one-line notice when it is about to happen, and the cache warm-up.

The env core (``sc_gym.env.step.step_envs`` and the physics kernels it calls) is compiled by
numba on first use and cached on disk (``cache=True``: in ``NUMBA_CACHE_DIR`` when set, else in
the ``__pycache__`` folders next to the sources).  The first compile takes about
:data:`COLD_COMPILE_S` seconds on 2 cores, with no output of numba's own: it looks like a hang.  So
the first env core of a process checks the cache, cheaply (the index file numba keeps for
``step_envs``: no compile, no code loaded), and when it holds nothing for this source and machine
logs one line through :mod:`logging` (logger ``"sc_gym"``, level INFO)::

    sc_gym: compiling the env core once, about 70 s; cached in .../site-packages/sc_gym/__pycache__

Where it goes (not through :mod:`warnings`: Gymnasium's and Stable-Baselines3's env checkers must
stay silent):

* logging not configured (no handler on ``"sc_gym"`` or above it, Python's default): the line goes
  to stderr, as Python's last-resort handler prints warnings, but at INFO;
* logging configured (e.g. ``logging.basicConfig(...)``, a handler on ``"sc_gym"``): it is an
  ordinary INFO record of the ``"sc_gym"`` logger, which the configuration shows or not;
* silenced: ``logging.getLogger("sc_gym").setLevel(logging.WARNING)``.

The check at the first env core covers a cold cache; a step specialization compiled later (a
residual env on a compiled base law has its own) is caught by numba's compile event for it.

``python -m sc_gym.apps.warmup`` (run by ``make install``) compiles the cache ahead: it makes, resets and
steps the env once raw and once as a residual env.
"""

from __future__ import annotations

import logging
import sys
from typing import Optional

__all__ = ["COLD_COMPILE_S", "core_cache_dir", "core_cache_is_cold", "notice_if_cold"]

logger = logging.getLogger("sc_gym")

#: the cold first make + reset + step of SliderCrankImpact-v1, s: its CPU time in bench/cold_start.py
#: (65-71 s, 2026-12, on 2 cores shared with other work; numba compiles on one core), rounded; the
#: notice says "about" this
COLD_COMPILE_S = 70

_STDERR = logging.StreamHandler(sys.stderr)
_STDERR.setFormatter(logging.Formatter("%(name)s: %(message)s"))

_checked = False  # the first env core of the process checked the cache (later ones need not)
_noticed = False  # the notice was given in this process


def _core_dispatcher():
    from sc_gym.env.step import step_envs

    return step_envs


def core_cache_dir() -> Optional[str]:
    """The folder of the env core's numba cache (None when numba's JIT or its cache is off)."""
    cache = getattr(_core_dispatcher(), "_cache", None)
    path = getattr(cache, "_cache_path", None)
    return str(path) if path else None


def core_cache_is_cold() -> bool:
    """True when using the env core will compile it: not compiled in this process and numba's
    on-disk index for ``step_envs`` has no entry for this source (its content hash), numba
    version and machine.  Reads one small file; False whenever that cannot be told (JIT or cache
    disabled, an unknown numba layout): the notice is then left out rather than wrong."""
    disp = _core_dispatcher()
    try:
        if disp.overloads:
            return False
        cache = disp._cache
        cache_file = getattr(cache, "_cache_file", None)
        if cache_file is None:  # numba's NullCache: nothing is cached, nothing to tell
            return False
        want = tuple(cache._index_key(None, disp.targetctx.codegen())[1:])  # (machine, code hashes)
        return not any(tuple(key[1:]) == want for key in cache_file._load_index())
    except Exception:  # noqa: BLE001 - an unknown numba layout: stay silent
        return False


def _notice(message: str) -> None:
    """Log ``message`` at INFO on the ``"sc_gym"`` logger; to stderr when logging is not configured."""
    if logger.hasHandlers():
        logger.info(message)
    elif logger.level <= logging.INFO:  # NOTSET (the default) or INFO and below: shown
        _STDERR.handle(logger.makeRecord(logger.name, logging.INFO, __file__, 0, message, None, None))


def _give_notice() -> bool:
    global _noticed
    if _noticed:
        return False
    _noticed = True
    _notice(f"compiling the env core once, about {COLD_COMPILE_S} s; cached in {core_cache_dir()}")
    return True


def notice_if_cold() -> bool:
    """Say so (:func:`_notice`) when the env core is about to compile; checked once a process
    (``sc_gym.env.core.EnvCore`` calls it).  Returns True when the notice was given."""
    global _checked
    if _checked:
        return False
    _checked = True
    return core_cache_is_cold() and _give_notice()


def _install_compile_listener() -> None:
    """Give the notice also when a specialization of the step compiles that the cache check did
    not cover (e.g. a residual env's, on a cache warmed by a raw env): numba's ``numba:compile``
    event, which numba raises only on a cache miss, so the warm path never sees it."""
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - an unknown numba layout: the cache check alone
        return

    class _StepCompiles(event.Listener):
        def on_start(self, ev):
            if ev.data.get("dispatcher") is _core_dispatcher():
                _give_notice()

        def on_end(self, ev):
            pass

    event.register("numba:compile", _StepCompiles())


_install_compile_listener()
