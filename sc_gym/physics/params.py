"""Rig parameters and run scenarios: loading, validation and derived quantities.

The rig (``configs/rig.yaml``, docs/model.md) is the physical laboratory set-up in SI units; a
scenario (``configs/scenarios/*.yaml``, docs/env.md) is one run: task, initial state, timing,
impact set-up, current limit and the controller.  Both are frozen dataclasses, validated on
load: a bad value raises :class:`ConfigError` naming the field, the value and what is allowed.

Times in a scenario are in the paper's dimensionless time tau = omega_1 * t (docs/model.md).
"""

from __future__ import annotations

import dataclasses
import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import numpy as np
import yaml

__all__ = [
    "ConfigError",
    "Rig",
    "Scenario",
    "config_dir",
    "positive_number",
    "load_rig",
    "load_scenario",
    "read_yaml",
    "register_controller_names",
    "scenario_names",
    "UniqueKeyLoader",
    "IMPACT_MODELS",
    "CFM_DAMPING_LAWS",
]

IMPACT_MODELS = ("none", "gmb", "cfm", "cfm_emc")
CFM_DAMPING_LAWS = ("exact", "lankarani_nikravesh", "hunt_crossley")
TASKS = ("position", "speed", "free")
INTEGRATORS = ("reference", "rk4")
HOLDS = ("zoh", "continuous")
REFERENCE_FORMS = ("printed", "factored")


class ConfigError(ValueError):
    """A configuration, scenario or call argument is out of its allowed range."""


def config_dir() -> Path:
    """Folder holding ``rig.yaml`` and ``scenarios/``.

    An installed wheel carries the configs as ``sc_gym/_configs``; an editable install (or a
    source checkout) reads the repository's top-level ``configs/``.
    """
    package = Path(__file__).resolve().parents[1]  # sc_gym/
    packaged = package / "_configs"
    if packaged.is_dir():
        return packaged
    return package.parent / "configs"


# ----------------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------------
def _bad(where: str, name: str, value: Any, allowed: str) -> ConfigError:
    return ConfigError(f"{where} field '{name}' = {value!r}: {allowed}")


def _number(where: str, name: str, value: Any) -> float:
    if isinstance(value, str):  # PyYAML reads '200.0e9' (no exponent sign) as a string
        try:
            value = float(value)
        except ValueError:
            raise _bad(where, name, value, "must be a real number") from None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise _bad(where, name, value, "must be a real number")
    v = float(value)
    if not math.isfinite(v):
        raise _bad(where, name, value, "must be finite")
    return v


def _positive(where: str, name: str, value: Any, unit: str) -> float:
    v = _number(where, name, value)
    if v <= 0.0:
        raise _bad(where, name, value, f"must be > 0 ({unit})")
    return v


def _nonneg(where: str, name: str, value: Any, unit: str) -> float:
    v = _number(where, name, value)
    if v < 0.0:
        raise _bad(where, name, value, f"must be >= 0 ({unit})")
    return v


def positive_number(name: str, value: Any, unit: str = "", numbers_only: bool = False) -> float:
    """``value`` as a float, or ConfigError "<name> = <value>: must be a finite number > 0 (<unit>)".

    The one positive-number check of the project.  ``numbers_only`` also refuses numeric strings
    (gains given in code); config files may give "1e-3"."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = float("nan")
    if numbers_only and isinstance(value, (str, bytes)):
        x = float("nan")
    if isinstance(value, bool) or not (math.isfinite(x) and x > 0):
        raise ConfigError(f"{name} = {value!r}: must be a finite number > 0" + (f" ({unit})" if unit else ""))
    return x


def _choice(where: str, name: str, value: Any, allowed: tuple) -> str:
    if value not in allowed:
        raise _bad(where, name, value, f"must be one of {list(allowed)}")
    return value


# ----------------------------------------------------------------------------------------
# the rig
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Rig:
    """The laboratory rig of docs/model.md (SI units; see ``configs/rig.yaml`` for each field).

    Derived quantities are properties: ``rho_A`` (kg/m), ``EI`` (N m^2), ``omega_1`` (rad/s, the
    rod's first pinned-pinned bending frequency), ``P_cr`` (N, Euler load pi^2 EI / l^2),
    ``modal_mass`` (kg, rho_A l / 2 for every sine mode) and ``modal_stiffness`` (N/m per mode).
    """

    crank_length: float = 0.06  # m
    rod_length: float = 0.30  # m
    rod_width: float = 0.020  # m
    rod_thickness: float = 0.0005  # m
    rod_youngs_modulus: float = 200e9  # Pa
    rod_density: float = 7850.0  # kg/m^3
    slider_mass: float = 0.03  # kg
    crank_inertia: float = 5.0e-5  # kg m^2
    torque_constant: float = 0.2  # N m / A
    viscous_friction: float = 1.0e-5  # N m s / rad
    n_modes: int = 2
    structural_damping: float = 0.0  # modal damping ratio
    current_limit: Optional[float] = 20.0  # A
    gravity: float = 0.0  # m/s^2 along -y
    free_slider_mass: float = 0.05  # kg
    restitution: float = 0.6
    max_penetration: float = 1.0e-4  # m
    cfm_damping: str = "exact"
    axial_stiffening: bool = False

    def __post_init__(self) -> None:
        w = "rig"
        for name, unit in [
            ("crank_length", "m"),
            ("rod_length", "m"),
            ("rod_width", "m"),
            ("rod_thickness", "m"),
            ("rod_youngs_modulus", "Pa"),
            ("rod_density", "kg/m^3"),
            ("slider_mass", "kg"),
            ("crank_inertia", "kg m^2"),
            ("torque_constant", "N m/A"),
            ("free_slider_mass", "kg"),
            ("max_penetration", "m"),
        ]:
            object.__setattr__(self, name, _positive(w, name, getattr(self, name), unit))
        for name, unit in [
            ("viscous_friction", "N m s/rad"),
            ("structural_damping", "dimensionless damping ratio"),
            ("gravity", "m/s^2"),
        ]:
            object.__setattr__(self, name, _nonneg(w, name, getattr(self, name), unit))
        if self.crank_length >= self.rod_length:
            raise _bad(
                w,
                "crank_length",
                self.crank_length,
                f"must be < rod_length = {self.rod_length} m (a slider-crank needs r < l)",
            )
        n = self.n_modes
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise _bad(w, "n_modes", n, "must be an integer >= 0 (0 = rigid rod)")
        object.__setattr__(self, "n_modes", int(n))
        if self.current_limit is not None:
            object.__setattr__(
                self, "current_limit", _positive(w, "current_limit", self.current_limit, "A")
            )
        r_e = _number(w, "restitution", self.restitution)
        if not 0.0 < r_e <= 1.0:
            raise _bad(w, "restitution", self.restitution, "must be in (0, 1]")
        object.__setattr__(self, "restitution", r_e)
        _choice(w, "cfm_damping", self.cfm_damping, CFM_DAMPING_LAWS)
        if not isinstance(self.axial_stiffening, (bool, np.bool_)):
            raise _bad(w, "axial_stiffening", self.axial_stiffening, "must be true or false")
        object.__setattr__(self, "axial_stiffening", bool(self.axial_stiffening))

    # derived quantities -----------------------------------------------------------------
    @property
    def rho_A(self) -> float:
        """Rod mass per length, kg/m."""
        return self.rod_density * self.rod_width * self.rod_thickness

    @property
    def EI(self) -> float:
        """Rod bending stiffness, N m^2 (bending in the plane of motion, about the thin axis)."""
        return self.rod_youngs_modulus * self.rod_width * self.rod_thickness**3 / 12.0

    @property
    def omega_1(self) -> float:
        """First pinned-pinned bending frequency of the rod, rad/s (the tau time base)."""
        return math.pi**2 * math.sqrt(self.EI / (self.rho_A * self.rod_length**4))

    @property
    def P_cr(self) -> float:
        """Euler buckling load of the pinned-pinned rod, N."""
        return math.pi**2 * self.EI / self.rod_length**2

    @property
    def modal_mass(self) -> float:
        """Generalised mass of every sine mode, kg (rho_A l / 2)."""
        return 0.5 * self.rho_A * self.rod_length

    @property
    def modal_stiffness(self) -> np.ndarray:
        """Generalised stiffness of modes 1..n, N/m: (EI l / 2) (i pi / l)^4."""
        i = np.arange(1, self.n_modes + 1, dtype=float)
        return 0.5 * self.EI * self.rod_length * (i * math.pi / self.rod_length) ** 4

    @property
    def modal_frequencies(self) -> np.ndarray:
        """Pinned-pinned bending frequencies of modes 1..n, rad/s (i^2 omega_1)."""
        return np.sqrt(self.modal_stiffness / self.modal_mass)

    def replace(self, **changes: Any) -> "Rig":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


class UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader that refuses a mapping naming a key twice (plain PyYAML keeps the last
    value silently); every YAML file of the project is read with it (:func:`read_yaml`)."""


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping of a YAML file names ``key`` twice (``lines``: where, 1-based)."""

    def __init__(self, key, lines, mark):
        super().__init__(None, None, f"duplicate key {key!r}", mark)
        self.key, self.lines = key, lines


def _unique_mapping(loader: UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":  # '<<: *base' may be overridden by the node's own keys
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.setdefault(key, key_node)
        except TypeError:  # an unhashable key: SafeConstructor reports it
            break
        if first is not key_node:
            raise DuplicateKeyError(key, (first.start_mark.line + 1, key_node.start_mark.line + 1), key_node.start_mark)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """One line of a PyYAML error: its problem and where (line, column)."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        context = f" ({exc.context})" if exc.context else ""
        return f"{exc.problem}{context}{where}"
    if isinstance(exc, yaml.reader.ReaderError):
        ch = chr(exc.character) if isinstance(exc.character, int) else exc.character
        return f"character {ch!r} at position {exc.position} is not allowed in YAML (a binary file?)"
    return " ".join(str(exc).split())


#: the largest config file read (the shipped ones are a few kB): a bigger one is refused, not read into memory
MAX_YAML_BYTES = 16 * 1024 ** 2


def read_yaml(path: Path, what: str) -> dict:
    """The mapping a YAML file holds ({} when empty), or ConfigError naming ``what``, the path and
    the problem: missing, a directory, unreadable, not UTF-8 text, not valid YAML, a key given
    twice, not a mapping.  The project's one reader of config files (:class:`UniqueKeyLoader`)."""
    try:
        info = Path(path).stat()
        if not stat.S_ISREG(info.st_mode) and not stat.S_ISDIR(info.st_mode):  # /dev/zero, a FIFO: endless or blocking
            raise ConfigError(f"{what} file {path} is not a regular file; give a YAML file")
        if info.st_size > MAX_YAML_BYTES:
            raise ConfigError(f"{what} file {path} is {info.st_size} bytes; a YAML config is at most "
                              f"{MAX_YAML_BYTES} bytes")
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{what} file not found: {path}") from None
    except IsADirectoryError:
        raise ConfigError(f"{what} file {path} is a directory; give a YAML file") from None
    except OSError as exc:  # permissions, a FIFO, a broken mount ...
        raise ConfigError(f"{what} file {path} cannot be read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} file {path} is not UTF-8 text (byte {raw[exc.start]:#04x} at offset {exc.start}); "
                          "give a YAML file") from None
    try:
        data = yaml.load(text, Loader=UniqueKeyLoader)
    except DuplicateKeyError as exc:
        raise ConfigError(f"{what} file {path}: key {exc.key!r} is given twice (lines {exc.lines[0]} and "
                          f"{exc.lines[1]}); give each key once") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what} file {path} is not valid YAML: {_yaml_problem(exc)}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{what} file {path} must hold a mapping of fields, got {type(data).__name__}")
    return data


def _check_keys(where: str, data: Mapping, allowed: set) -> None:
    unknown = sorted(set(data) - allowed, key=repr)
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {unknown}; allowed fields are {sorted(allowed)}")


def load_rig(path: Union[str, Path, None] = None, overrides: Optional[Mapping[str, Any]] = None) -> Rig:
    """Load and validate a rig.

    Parameters
    ----------
    path : str or Path, optional
        A rig YAML file; default the shipped ``configs/rig.yaml``.
    overrides : dict, optional
        Field values that replace the file's (e.g. ``{"n_modes": 0}``).

    Returns
    -------
    Rig
        Frozen and validated; raises :class:`ConfigError` on a bad or unknown field.
    """
    if path is not None and not isinstance(path, (str, os.PathLike)):
        raise ConfigError(f"load_rig path = {path!r}: must be a path to a rig YAML file (str or Path) or None "
                          "(the shipped configs/rig.yaml)")
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ConfigError(f"load_rig overrides = {overrides!r}: must be a mapping of rig fields to values, "
                          "e.g. {'n_modes': 0}")
    p = Path(path) if path is not None else config_dir() / "rig.yaml"
    data = read_yaml(p, "rig")
    allowed = {f.name for f in dataclasses.fields(Rig)}
    _check_keys(f"rig {p}", data, allowed)
    if overrides:
        _check_keys("rig overrides", overrides, allowed)
        data = {**data, **dict(overrides)}
    try:
        return Rig(**data)
    except ConfigError as exc:  # a field's error, told with the file it came from
        raise ConfigError(f"{exc} (in {p}{' with overrides ' + repr(dict(overrides)) if overrides else ''})") from None


# ----------------------------------------------------------------------------------------
# scenarios
# ----------------------------------------------------------------------------------------
_CONTROLLER_NAMES: list = []  # at most one callable task -> names, registered by the controller library


def register_controller_names(names_of) -> None:
    """Register ``names_of(task) -> list`` of the controller names a scenario's ``controller`` may
    give.  ``baselines`` registers ``baselines.names`` when it is imported (the physics layer never
    imports the controller layer); from then on a scenario naming an unknown controller, or one of
    the other task, is refused when it is loaded."""
    if not callable(names_of):
        raise ConfigError(f"controller names = {names_of!r}: must be callable")
    _CONTROLLER_NAMES[:] = [names_of]


#: Sentinel for a scenario that leaves ``current_limit`` out: the rig's rating applies.
RIG_RATING = "rig"


@dataclass(frozen=True)
class Scenario:
    """One run (docs/env.md). Times in tau = omega_1 t; angles in rad; speeds in rad/tau.

    ``current_limit`` is a number (A), ``None`` (no limit) or ``"rig"`` (the rig's rating; what a
    scenario file that leaves the field out means).
    """

    name: str
    task: str = "free"  # position | speed | free
    theta0: float = 0.0  # rad
    dtheta0: float = 0.0  # rad/tau
    theta_star: Optional[float] = None  # rad (position task)
    dtheta_star: Optional[float] = None  # rad/tau (speed task)
    reference_time_scale: float = 1.0  # kappa, multiplies omega_nr and lambda_r
    reference_form: str = "printed"  # printed | factored
    tau_end: float = 20.0  # tau
    control_dt: float = 0.02  # tau
    tau_switch: Optional[float] = None  # tau, stabilizer switch time tau_t
    impact: str = "none"
    x_P0: Optional[float] = None  # m
    side: Optional[int] = None  # +1: P on B's +x side, -1: on the -x side
    current_limit: Union[float, None, str] = RIG_RATING  # A | None | "rig"
    integrator: str = "rk4"
    hold: Optional[str] = None
    controller: Optional[str] = None
    randomize_ranges: Optional[dict] = None
    description: str = ""

    def __post_init__(self) -> None:
        w = f"scenario '{self.name}'"
        _choice(w, "task", self.task, TASKS)
        for name in ("theta0", "dtheta0", "reference_time_scale", "tau_end", "control_dt"):
            object.__setattr__(self, name, _number(w, name, getattr(self, name)))
        for name in ("reference_time_scale", "tau_end", "control_dt"):
            if getattr(self, name) <= 0:
                raise _bad(w, name, getattr(self, name), "must be > 0")
        if self.control_dt > self.tau_end:
            raise _bad(w, "control_dt", self.control_dt, f"must be <= tau_end = {self.tau_end}")
        for name in ("theta_star", "dtheta_star", "tau_switch", "x_P0"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _number(w, name, v))
        if self.tau_switch is not None and self.tau_switch < 0:
            raise _bad(w, "tau_switch", self.tau_switch, "must be >= 0")
        if self.task == "position" and self.theta_star is None:
            raise _bad(w, "theta_star", None, "a position task needs theta_star (rad)")
        if self.task == "speed" and self.dtheta_star is None:
            raise _bad(w, "dtheta_star", None, "a speed task needs dtheta_star (rad/tau)")
        _choice(w, "reference_form", self.reference_form, REFERENCE_FORMS)
        _choice(w, "impact", self.impact, IMPACT_MODELS)
        _choice(w, "integrator", self.integrator, INTEGRATORS)
        if self.hold is not None:
            _choice(w, "hold", self.hold, HOLDS)
        if self.side is not None and self.side not in (1, -1):
            raise _bad(w, "side", self.side, "must be +1 or -1")
        if self.current_limit is not None and self.current_limit != RIG_RATING:
            object.__setattr__(self, "current_limit", _positive(w, "current_limit", self.current_limit, "A"))
        if self.randomize_ranges is not None and not isinstance(self.randomize_ranges, dict):
            raise _bad(w, "randomize_ranges", self.randomize_ranges, "must be a mapping of ranges")
        if self.controller is not None:
            if not isinstance(self.controller, str):
                raise _bad(w, "controller", self.controller, "must be a controller name or null")
            if _CONTROLLER_NAMES:  # the controller library is loaded: the name must be one of its task's
                allowed = _CONTROLLER_NAMES[0](self.task) if self.task != "free" else []
                if self.controller not in allowed:
                    raise _bad(w, "controller", self.controller,
                               f"must be one of the {self.task} task's controllers {allowed} or null"
                               if allowed else "the free task runs without a controller: must be null")

    def resolved_current_limit(self, rig: Rig) -> Optional[float]:
        """The limit in amperes this scenario applies on ``rig`` (``None``: no limit)."""
        if self.current_limit == RIG_RATING:
            return rig.current_limit
        return self.current_limit

    def replace(self, **changes: Any) -> "Scenario":
        return dataclasses.replace(self, **changes)


_ALIASES = {"lab": "lab_{task}", "paper": "paper_{task}"}


def scenario_names() -> list:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in (config_dir() / "scenarios").glob("*.yaml"))


def load_scenario(name_or_path: Union[str, Path], task: str = "position") -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped scenario's name (``"fig6"``, ``"lab_speed"``, ...), the aliases ``"lab"`` and
        ``"paper"`` (resolved by ``task``), or a path to a YAML file.
    task : {"position", "speed"}
        Which variant the aliases ``lab``/``paper`` pick.
    """
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise ConfigError(f"scenario = {name_or_path!r}: must be a shipped scenario's name {scenario_names()}, "
                          "'lab', 'paper' or a path to a .yaml file")
    s = str(name_or_path)
    if s in _ALIASES:
        _choice("load_scenario", "task", task, ("position", "speed"))
        s = _ALIASES[s].format(task=task)
    p = Path(s)
    if p.suffix not in (".yaml", ".yml"):
        p = config_dir() / "scenarios" / f"{s}.yaml"
        if not p.is_file():
            raise ConfigError(
                f"scenario '{name_or_path}' not found; shipped scenarios are {scenario_names()} "
                "(or pass a path to a .yaml file)"
            )
    data = read_yaml(p, "scenario")
    allowed = {f.name for f in dataclasses.fields(Scenario)}
    _check_keys(f"scenario {p}", data, allowed)
    data.setdefault("name", p.stem)
    try:
        return Scenario(**data)
    except ConfigError as exc:  # a field's error, told with the file it came from
        raise ConfigError(f"{exc} (in {p})") from None
