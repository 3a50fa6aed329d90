"""The compiled env core of ``SliderCrankImpact-v0``: N envs in arrays, one compiled call a step.

Both faces of the env use it: :class:`sc_gym.env.single.single.SliderCrankImpactEnv` is the core with N = 1 and
:class:`sc_gym.env.vector.SliderCrankImpactVectorEnv` the core with N envs.  One call of
:meth:`EnvCore.step` advances every env of a mask by one control interval, with no Python inside
the interval:

1. the current, held over the interval (zero-order hold): the action ``a`` times the limit, or
   with a base controller ``base(tau, xc, plant) + scale a`` (its compiled law, ``baselines.compiled``),
   clipped at the limit (the only clipping);
2. RK4 sub-steps of the plant with contact onset/end located per env and the CFM refinement
   (the physics kernel :func:`sc_gym.physics.kernels.advance_step`, the same one ``simulate`` uses), and
   the reference model, the error integrals and the base controller's states integrated along
   the same stages;
3. the reward terms (:mod:`sc_gym.env.reward`), divergence and success (:mod:`sc_gym.env.termination`),
   the observation (:mod:`sc_gym.env.observation`) and the info figures.

Per-plant parameters (randomized plants, :mod:`sc_gym.env.randomization`) are drawn in Python at
reset and written into the env's row of the plant table.  Time is tau; SI otherwise.

State layout of one env (a row of ``EnvCore.state``; :class:`StateLayout` names the slices):
``y = [q (k), q' (k), x_P, v_P, I]`` (the plant, ``sc_gym.physics.kernels``), ``xr`` (4: the task's
reference and error integrals, ``sc_gym.env.tracking``), ``xo`` (the base controller's own states),
``cs`` (the contact state), the step index, the speed-tail counters and the done flag.
"""

from __future__ import annotations

import time
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np
from numba import get_num_threads

from baselines.compiled import LAW_NONE, CompiledLaw

from sc_gym.physics import kernels as kern
from sc_gym.env import observation as obsm
from sc_gym.env import reward as rwm
from sc_gym.env.step import observe_envs, serve_envs, step_envs
from sc_gym.env.step_layout import (
    CF_HFREE,
    CF_LIMIT,
    CF_MAXDDTH,
    CF_MAXDTH,
    CF_POSITION,
    CF_RA0,
    CF_RA1,
    CF_RA2,
    CF_RECORD,
    CF_RESIDUAL,
    CF_SCALE,
    CF_SIDE,
    CF_TARGET,
    CF_TAU_END,
    CF_VERSION,
    CF_XIM,
    IN_CONTACT,
    IN_E,
    IN_G,
    IN_RATIO,
    IN_REF,
    IN_SUCCESS,
    IN_TAU,
    IN_TERM,
    IN_TRUNC,
    IN_U,
    IN_UBASE,
    IN_UCMD,
    IN_URES,
    INFO_NAMES,
    LAW_EXTERNAL,
    LY_CS,
    LY_DONE,
    LY_K,
    LY_TN,
    LY_TOK,
    LY_UP,
    LY_W,
    LY_XO,
    LY_XR,
    LY_Y,
    N_CF,
    N_INFO,
    N_PL,
    PL_CODE,
    PL_CRATIO,
    PL_MB,
    PL_RE,
    StepArrays,
    work_width,
)
from sc_gym.env import handoff
from sc_gym.physics.validity import axial_ratio_state
from sc_gym.simulation.controller import PlantState
from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.impact import cfm_damping_ratio
from sc_gym.simulation.integrate_rk4 import impact_events
from sc_gym.env import warmup

__all__ = ["StateLayout", "CoreSpec", "EnvCore", "LAW_EXTERNAL", "N_INFO", "INFO_NAMES", "MIN_ENVS_PER_THREAD",
           "InfoField", "InfoGroup", "info_reader", "STEP_INFO", "RESIDUAL_INFO", "END_INFO", "VALIDITY_INFO", "write_start_figures",
           # the info table's columns (sc_gym.env.step), for the faces
           "IN_TAU", "IN_REF", "IN_E", "IN_G", "IN_U", "IN_UCMD", "IN_UBASE", "IN_URES", "IN_CONTACT", "IN_RATIO",
           "IN_TERM", "IN_TRUNC", "IN_SUCCESS"]

EVENT_ROWS = 16
TRACE_ROWS = 2048
#: a parallel step gives each thread at least this many envs (fewer: one thread): with the spinning
#: hand-off two threads gave 1.3x one thread at N = 64 (residual), and 1.0-1.2x at N = 16-32
MIN_ENVS_PER_THREAD = 32


# ------------------------------------------------------------------------------------------
# the info schema of both faces: info key -> column of the info table -> transform
# ------------------------------------------------------------------------------------------
#: an info key's transform of its column's value ``{v}`` (an expression; ``rod_length``: l, m)
FIGURE = "{v}"
FLAG = "{v} != 0.0"
PER_ROD_LENGTH = "{v} / rod_length"


class InfoField(NamedTuple):
    """One info key read from a column of the core's info table (``INFO_NAMES``) through its
    transform: ``FIGURE`` (the value as it is), ``FLAG`` (``v != 0``) or ``PER_ROD_LENGTH`` (the
    deflection ratio ||G|| / l).  The value is a Python float (the single env's info) or a row of
    the transposed table (the vector env's, one value per sub-env) alike."""

    key: str
    column: int
    transform: str = FIGURE


class InfoGroup:
    """Info fields read together into one dict: ``group.read(values, rod_length)`` gives the
    group's keys from ``values`` indexed by column, an info-table row as a list (one env) or the
    table transposed, (N_INFO, N) (one array per key).  ``read`` is a function made from the
    fields, a dict display of ``transform(values[column])``: as fast as a hand-written one (the
    single env builds one per step)."""

    def __init__(self, *fields: InfoField):
        self.fields = fields
        #: the group's part of a dict display (``info_reader``)
        self.items = ", ".join(f"{f.key!r}: " + f.transform.format(v=f"values[{int(f.column)}]") for f in fields)
        self.read = info_reader(self)


def info_reader(*parts):
    """One function ``read(values, rod_length, *args)`` that reads info groups into one dict, a
    single dict display (the single env builds its info once per step: one call instead of one a
    group).  ``parts``, in the dict's key order: an :class:`InfoGroup` (its keys), a string (a key
    whose value is the reader's next argument) or a pair ``(key, InfoGroup)`` (a nested dict)."""
    items, args, keys = [], [], []
    for part in parts:
        if isinstance(part, InfoGroup):
            items.append(part.items)
            keys += [f.key for f in part.fields]
        elif isinstance(part, str):
            items.append(f"{part!r}: {part}")
            args.append(part)
            keys.append(part)
        else:
            key, group = part
            items.append(f"{key!r}: {{{group.items}}}")
            keys.append(key)
    scope: dict = {}
    signature = ", ".join(["values", "rod_length", *args])
    exec(f"def read({signature}):\n    return {{{', '.join(items)}}}\n", scope)  # noqa: S102 - our own fields
    read = scope["read"]
    read.__doc__ = "The info keys " + ", ".join(keys) + " from an info row."
    return read


#: the keys of every step's and reset's info, in order
STEP_INFO = InfoGroup(InfoField("tau", IN_TAU), InfoField("reference", IN_REF),
                      InfoField("tracking_error", IN_E), InfoField("G_norm", IN_G),
                      InfoField("current", IN_U), InfoField("current_demand", IN_UCMD),
                      InfoField("contact", IN_CONTACT, FLAG))
#: the keys of a residual run's step info
RESIDUAL_INFO = InfoGroup(InfoField("base_current", IN_UBASE),
                          InfoField("residual_current", IN_URES))
#: the key of the last step's info
END_INFO = InfoGroup(InfoField("success", IN_SUCCESS, FLAG))
#: the keys of ``info["validity"]``
VALIDITY_INFO = InfoGroup(InfoField("deflection_ratio", IN_G, PER_ROD_LENGTH),
                          InfoField("axial_load_ratio", IN_RATIO))
#: the columns a reset sets from its start figures (``EnvSpec.start_figures``, in its order), and
#: those it sets to 0 (the time, the currents, no contact)
START_FIGURE_COLUMNS = (IN_REF, IN_E, IN_G, IN_RATIO)
START_ZERO_COLUMNS = (IN_TAU, IN_U, IN_UCMD, IN_CONTACT)


def write_start_figures(values, figures) -> None:
    """Set a reset's columns in ``values`` (an info row, a list or an array view) from its start
    figures (reference, tracking error, ||G||, axial load ratio)."""
    for c in START_ZERO_COLUMNS:
        values[c] = 0.0
    for c, v in zip(START_FIGURE_COLUMNS, figures):
        values[c] = v


@dataclass(frozen=True)
class StateLayout:
    """Column slices of one env's state row (see the module docstring)."""

    n_q: int
    n_own: int

    @property
    def ny(self) -> int:
        return 2 * self.n_q + 3

    def offsets(self) -> np.ndarray:
        y = 0
        xr = y + self.ny
        xo = xr + 4
        cs = xo + self.n_own
        k = cs + kern.N_CS
        return np.array([y, xr, xo, self.n_own, cs, k, k + 1, k + 2, k + 3, k + 4, k + 5], dtype=np.int64)

    @property
    def width(self) -> int:
        return int(self.offsets()[LY_W])

    def slices(self) -> dict:
        o = self.offsets()
        return {"y": slice(o[LY_Y], o[LY_Y] + self.ny), "xr": slice(o[LY_XR], o[LY_XR] + 4),
                "xo": slice(o[LY_XO], o[LY_XO] + self.n_own), "cs": slice(o[LY_CS], o[LY_CS] + kern.N_CS),
                "step": o[LY_K], "tail_n": o[LY_TN], "tail_ok": o[LY_TOK], "done": o[LY_DONE], "u_prev": o[LY_UP]}


@dataclass
class CoreSpec:
    """Everything an env core needs that does not change between episodes (built by
    ``sc_gym.env.single.single.EnvSpec`` from the env's arguments)."""

    task: str
    model: SliderCrankModel  # the nominal model (controllers, observation, tau base)
    grid: np.ndarray  # tau
    current_limit: float  # A
    side: int
    target: float  # theta* (rad) or theta'* (rad/tau)
    reference_a: np.ndarray  # tracker's reference-model coefficients
    reward: np.ndarray  # reward.reward_params
    termination: np.ndarray  # termination.termination_params
    observation: np.ndarray  # observation.observation_params
    substep: float  # largest RK4 sub-step, tau
    max_dtheta: float  # rad per sub-step through the crank's speed
    max_ddtheta: float  # rad per sub-step through the motor's acceleration bound
    version: int = 0  # env version: 0 (v0's reward and observation) or 1 (docs/env.md's v1)


def _timed_step(lo, hi, mask, actions, ub, table, args) -> float:
    """A worker thread's range of :func:`step_envs` (the blocking pool off x86-64); returns when it
    finished (perf_counter)."""
    step_envs(lo, hi, mask, actions, ub, table, args)
    return time.perf_counter()


# ------------------------------------------------------------------------------------------
# the Python side: arrays, reset, one call per step
# ------------------------------------------------------------------------------------------
class EnvCore:
    """The state of ``num_envs`` envs in arrays and their compiled step.

    Parameters
    ----------
    spec : CoreSpec
    num_envs : int
    parallel : bool
        Spread envs over threads: ``numba.get_num_threads()`` of them (``NUMBA_NUM_THREADS``,
        default all cores), each stepping a contiguous range of envs in the compiled call with the
        GIL released; the calling thread steps the first range, the single env steps in it alone.
        On x86-64 the workers wait for their next range spinning in compiled code for at most
        ``sc_gym.env.handoff.SPIN_S`` and then block (:class:`sc_gym.env.handoff.SpinPool`); elsewhere they
        block in a thread pool.
    record : bool
        Keep the stage states of each interval (the slow path of a Python base controller, N = 1).
    """

    def __init__(self, spec: CoreSpec, num_envs: int, parallel: bool = False, record: bool = False):
        warmup.notice_if_cold()  # one line through logging when the compiled step is not cached yet
        self.spec = spec
        self.num_envs = N = int(num_envs)
        if record and N != 1:
            raise ValueError(f"record mode (a Python base controller's stage states) needs num_envs = 1, got {N}")
        model = spec.model
        self.n = n = model.n_modes
        self.k = k = n + 1
        self.ny = 2 * k + 3
        self.parallel = bool(parallel)
        self._a, self._b = model.kernel_args[1], model.kernel_args[2]
        self.npr = model.kernel_args[0].shape[0]
        self.plant = np.zeros((N, self.npr + 2 * n + N_PL))
        self.plant_models = [model] * N
        cfg = np.zeros(N_CF)
        cfg[CF_LIMIT] = spec.current_limit
        cfg[CF_HFREE] = spec.substep
        cfg[CF_MAXDTH] = spec.max_dtheta
        cfg[CF_MAXDDTH] = spec.max_ddtheta
        cfg[CF_XIM] = model.rig.max_penetration
        cfg[CF_SIDE] = float(spec.side)
        cfg[CF_TARGET] = spec.target
        cfg[CF_POSITION] = 1.0 if spec.task == "position" else 0.0
        cfg[CF_TAU_END] = float(spec.grid[-1])
        ra = np.asarray(spec.reference_a, float)
        cfg[CF_RA0], cfg[CF_RA1] = ra[0], ra[1]
        cfg[CF_RA2] = ra[2] if ra.shape[0] > 2 else 0.0
        cfg[CF_RECORD] = 1.0 if record else 0.0
        cfg[CF_VERSION] = float(spec.version)
        self.cfg = cfg
        self.n_obs = len(obsm.observation_names(spec.task, n, spec.version))
        self.obs = np.zeros((N, self.n_obs), dtype=np.float32)
        self.rew = np.zeros(N)
        self.terms = np.zeros((N, rwm.N_TERMS))
        self.info = np.zeros((N, N_INFO))
        self.events = np.zeros((N, EVENT_ROWS, kern.N_EV))
        self.trace = np.zeros((N, TRACE_ROWS, 2))
        self.rec = np.zeros((N if record else 1, (1 << 14) if record else 4, self.ny + 2))
        self.counts = np.zeros((N, kern.N_CT), dtype=np.int64)
        self.stg = np.zeros((N, 4, self.ny + 1))
        self._traces = [[] for _ in range(N)]  # contact samples of each env's running contact
        self._pool = None  # worker threads of the parallel step (SpinPool or ThreadPoolExecutor), made on first use
        self._pool_size = 0
        self._main_share = 0.5  # of the envs stepped in the calling thread (see _balance)
        # the parallel step's mask, actions and base currents: the workers' arrays for every step
        self._mask = np.zeros(N, dtype=np.bool_)
        self._act = np.zeros(N)
        self._ub = np.zeros(N)
        self.set_base(None)

    # -- base controller ---------------------------------------------------------------
    def integrates_reference_of(self, law: CompiledLaw) -> bool:
        """True when the law's reference model and target are the env's own (its shared states are
        then the env's tracker states)."""
        return bool(np.array_equal(np.asarray(law.reference_a, float), np.asarray(self.spec.reference_a, float))
                    and float(law.target) == float(self.spec.target) and law.n_shared > 0)

    def set_base(self, law: Optional[CompiledLaw], scale: float = 0.0) -> None:
        """Run residual on a compiled law (``law``), on an external (Python) base current given at
        each step (``law=None`` with ``scale > 0``), or raw (``law=None``, ``scale=0``)."""
        spec = self.spec
        model = spec.model
        if law is None:
            self.law = LAW_EXTERNAL if scale > 0 else LAW_NONE
            self.n_shared = 0
            self.law_arrays = (np.zeros(1), np.zeros(1), None)  # no table: the step compiles no law code
            self.law_models = (model.kernel_args, model.kernel_args)
            n_own = 0
        else:
            if not self.integrates_reference_of(law):
                raise ValueError("the base controller's reference model or target differs from the env's; the core "
                                 "integrates one reference for the reward and the controller")
            self.law = int(law.code)
            self.n_shared = int(law.n_shared)
            self.law_arrays = (np.ascontiguousarray(law.cp, float), np.ascontiguousarray(law.vec, float),
                               np.ascontiguousarray(law.table, float))
            self.law_models = (law.model_args, law.aux_args)
            n_own = int(law.n_states) - int(law.n_shared)
        self.cfg[CF_RESIDUAL] = 1.0 if scale > 0 else 0.0
        self.cfg[CF_SCALE] = float(scale)
        self.layout = StateLayout(self.k, n_own)
        self.lay = self.layout.offsets()
        self.slices = self.layout.slices()
        W = self.layout.width
        self.state = np.zeros((self.num_envs, W))
        self.work = np.zeros((self.num_envs, work_width(self.ny, W, n_own, self.k)))
        self.kx = np.zeros((self.num_envs, 4, 4 + n_own))
        self._bind()

    def _bind(self) -> None:
        """The compiled step's arrays (a :class:`StepArrays` as a plain tuple), bound once."""
        sp = self.spec
        cp, vec, table = self.law_arrays
        mkm, akm = self.law_models
        self._zeros = np.zeros(self.num_envs)
        self.close()  # the workers hold the previous arrays
        self._table = table  # the step's own argument (None: no law code compiled)
        self._args = tuple(StepArrays(
            S=self.state, P=self.plant, lay=self.lay, npr=self.npr, n=self.n, cfg=self.cfg, a=self._a, b=self._b,
            grid=sp.grid, rp=sp.reward, tp=sp.termination, sp=sp.observation, law=self.law, n_shared=self.n_shared,
            cp=cp, vec=vec, mkm=mkm, akm=akm, OBS=self.obs, REW=self.rew, TERMS=self.terms,
            INFO=self.info, EV=self.events, TR=self.trace, REC=self.rec, CNT=self.counts, WK=self.work, STG=self.stg,
            KX=self.kx))

    # -- reset ---------------------------------------------------------------------------
    def load_plant(self, i: int, plant_model: SliderCrankModel) -> None:
        """Write a plant's parameters into env i's row of the plant table."""
        prm, _, _, kmod, cmod = plant_model.kernel_args
        n, npr = self.n, self.npr
        row = self.plant[i]
        row[:npr] = prm
        row[npr:npr + n] = kmod
        row[npr + n:npr + 2 * n] = cmod
        rig = plant_model.rig
        pl = row[npr + 2 * n:]
        pl[PL_RE] = rig.restitution
        pl[PL_CRATIO] = cfm_damping_ratio(rig.restitution, rig.cfm_damping)
        pl[PL_MB] = rig.slider_mass
        self.plant_models[i] = plant_model

    def set_impact(self, i: int, code: int) -> None:
        self.plant[i, self.npr + 2 * self.n + PL_CODE] = float(code)

    def reset_state(self, i: int, y0: np.ndarray, xr0: np.ndarray, xo0: np.ndarray) -> None:
        """Start env i's episode at plant state y0 with tracker states xr0 and base states xo0."""
        row = self.state[i]
        row[:] = 0.0
        s = self.slices
        row[s["y"]] = y0
        row[s["xr"]] = xr0
        row[s["xo"]] = xo0
        row[s["tail_ok"]] = 1.0
        self._traces[i] = []

    def observe(self, mask: np.ndarray) -> np.ndarray:
        observe_envs(mask, self.state, self.plant, self.lay, self.npr, self.n, self.cfg,
                     self.spec.observation, self.spec.grid, self.obs)
        return self.obs

    # -- step ----------------------------------------------------------------------------
    def step(self, actions: np.ndarray, mask: np.ndarray, base_currents: Optional[np.ndarray] = None) -> None:
        """Advance every env with mask[i] by one control interval; results in ``obs``, ``rew``,
        ``terms``, ``info`` (columns ``INFO_NAMES``); :meth:`finished_impacts` gives the impacts."""
        ub = self._zeros if base_currents is None else base_currents
        N = self.num_envs
        threads = min(get_num_threads(), N // MIN_ENVS_PER_THREAD) if self.parallel else 1
        if threads <= 1:
            step_envs(0, N, mask, actions, ub, self._table, self._args)
            return
        np.copyto(self._mask, mask)
        np.copyto(self._act, actions)
        np.copyto(self._ub, ub)
        bounds = self._bounds(N, threads)
        if handoff.SUPPORTED:
            pool = self._spin_pool(threads)
            t0 = pool.post([(bounds[t], bounds[t + 1]) for t in range(1, threads)])
            step_envs(bounds[0], bounds[1], self._mask, self._act, self._ub, self._table, self._args)  # this thread: the first range
            t_main = handoff.now_cycles()
            t_workers = pool.wait()
        else:
            pool = self._thread_pool(threads)
            t0 = time.perf_counter()
            futures = [pool.submit(_timed_step, bounds[t], bounds[t + 1], self._mask, self._act, self._ub, self._table,
                                   self._args)
                       for t in range(1, threads)]
            step_envs(bounds[0], bounds[1], self._mask, self._act, self._ub, self._table, self._args)
            t_main = time.perf_counter()
            t_workers = max(f.result() for f in futures)
        self._balance(t_main - t0, t_workers - t0)

    def _spin_pool(self, threads: int) -> "handoff.SpinPool":
        pool = self._pool
        if pool is None or self._pool_size != threads or not pool.alive():
            self.close()
            pool = handoff.SpinPool(threads - 1, serve_envs, (self._mask, self._act, self._ub, self._table, self._args))
            self._finalizer = weakref.finalize(self, pool.close)
            self._pool, self._pool_size, self._main_share = pool, threads, 1.0 / threads
        return pool

    def _thread_pool(self, threads: int) -> ThreadPoolExecutor:
        if self._pool is None or self._pool_size != threads:
            self.close()
            self._pool = ThreadPoolExecutor(max_workers=threads - 1, thread_name_prefix="sc_gym-core")
            self._pool_size, self._main_share = threads, 1.0 / threads
        return self._pool

    def _bounds(self, N: int, threads: int) -> list:
        """Range bounds: this thread's share first (``self._main_share`` of the envs), the rest
        split equally among the worker threads."""
        m = int(round(self._main_share * N))
        return [0] + [m + ((N - m) * t) // (threads - 1) for t in range(threads)]

    def _balance(self, dt_main: float, dt_workers: float) -> None:
        """Move this thread's share so that it and the workers finish together (the calling thread
        starts its range after handing out the others, and envs in contact cost more).  Which env
        runs where does not change any result."""
        T = max(dt_main, dt_workers)
        if T > 0:
            self._main_share = min(0.9, max(0.1, self._main_share + 0.25 * (dt_workers - dt_main) / T * self._main_share))

    def close(self) -> None:
        """Stop the worker threads of the parallel step (made again on the next step)."""
        if self._pool is None:
            return
        if isinstance(self._pool, handoff.SpinPool):
            self._finalizer()  # the pool's close, once (also run if the core is collected)
        else:
            self._pool.shutdown()
        self._pool, self._pool_size = None, 0

    # -- views ---------------------------------------------------------------------------
    def y(self, i: int) -> np.ndarray:
        return self.state[i, self.slices["y"]]

    def xr(self, i: int) -> np.ndarray:
        return self.state[i, self.slices["xr"]]

    def xo(self, i: int) -> np.ndarray:
        return self.state[i, self.slices["xo"]]

    def cs(self, i: int) -> np.ndarray:
        return self.state[i, self.slices["cs"]]

    def step_index(self, i: int) -> int:
        return int(self.state[i, self.slices["step"]])

    def done(self, i: int) -> bool:
        return bool(self.state[i, self.slices["done"]] != 0.0)

    def plant_state(self, i: int) -> PlantState:
        """Env i's exact plant state at its current instant (tau units)."""
        return PlantState.from_vector(float(self.spec.grid[self.step_index(i)]), self.y(i),
                                      float(self.state[i, self.slices["u_prev"]]))

    def contact(self, i: int) -> bool:
        """True while env i's CFM contact lasts."""
        return bool(self.cs(i)[kern.CS_ACTIVE] != 0.0)

    def axial_ratio_now(self, i: int, current: float = 0.0) -> float:
        """Env i's validity figure (largest compressive N / P_cr) at its state, current given (A)."""
        cs = self.cs(i)
        y = self.y(i)
        km = self.plant_models[i].kernel_args
        return float(axial_ratio_state(y, current, self.cfg[CF_SIDE], self.contact(i), cs[kern.CS_K], cs[kern.CS_MU], *km,
                                       np.empty(self.ny)))

    def ok(self, i: int) -> bool:
        """Env i's last step ran without an integrator error."""
        return bool(self.counts[i, kern.CT_STATUS] == kern.OK)

    def recorded_stages(self, i: int) -> np.ndarray:
        """Rows [tau, h, y] of the last step's RK4 stages (record mode)."""
        return self.rec[i, : int(self.counts[i, kern.CT_REC])]

    def touched(self) -> np.ndarray:
        """Per env: its last step sampled a contact or finished an impact (bool array)."""
        c = self.counts
        return (c[:, kern.CT_TRACE] > 0) | (c[:, kern.CT_EVENTS] > 0)

    def finished_impacts(self, i: int) -> list:
        """The ImpactEvents that finished in env i's last step (contact samples of a contact that
        runs over several steps are gathered until it ends).  Call once after each step of env i."""
        c = self.counts[i]
        if c[kern.CT_STATUS] != kern.OK:
            return []
        nt = int(c[kern.CT_TRACE])
        if nt:
            self._traces[i].append(self.trace[i, :nt].copy())
        ne = int(c[kern.CT_EVENTS])
        if not ne:
            return []
        events, self._traces[i] = impact_events(self.events[i, :ne], self._traces[i])
        return events

    def base_state(self, i: int) -> np.ndarray:
        """The base controller's state vector in its own layout (shared reference states, then its own)."""
        return np.concatenate([self.xr(i)[: self.n_shared], self.xo(i)])
