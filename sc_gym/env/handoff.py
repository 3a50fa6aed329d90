"""Spin-then-block hand-off between the env core's threads (x86-64): compiled primitives and the
slots of a worker's control row.

A worker thread of the parallel core step (:class:`sc_gym.env.core.EnvCore`) waits for its next
range of envs in compiled code, polling its control row for a bounded time (``SPIN_S``) before it
goes back to Python and blocks on a condition.  While it spins, the calling thread hands it a
range by two stores and finds it finished by one load, with no GIL and no OS wake-up on the way:
a ``ThreadPoolExecutor`` round trip cost about 50 us here (the worker woken by the OS, the GIL
handed back and forth), and at N = 256 the second thread added only 3-8 % to the env-steps/s;
the spinning hand-off's round trip is about 3 us.  Bounded spinning keeps the property that idle
threads block: a thread spins at most ``SPIN_S`` after its last range, then sleeps until the
next one is posted (the slow path: the OS wakes it).

Memory order: the loads are acquire and the stores release (LLVM atomics), so the range and the
envs' rows written before a release store are seen by the thread that acquires it.  The cycle
counter is the CPU's time-stamp counter (``llvm.readcyclecounter``); ``cycles_per_second``
calibrates it against ``time.perf_counter``.  ``SUPPORTED`` is False off x86-64, where the core
uses its blocking thread pool instead.
"""

from __future__ import annotations

import os
import platform
import threading
import time

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["SpinPool", "SUPPORTED", "SPIN_S", "atomic_load", "atomic_store", "cycle_count", "spin_pause", "cycles_per_second",
           "next_range", "finish_range", "wait_done",
           "C_POSTED", "C_LO", "C_HI", "C_STOP", "C_SPIN", "C_DONE", "C_END", "C_SLEEPING", "C_WIDTH"]

#: the compiled hand-off needs the x86 time-stamp counter and ``pause``
SUPPORTED = platform.machine().lower() in ("x86_64", "amd64")
#: seconds a waiting thread spins before it blocks (a worker between ranges; the caller for its
#: workers): longer than an RL loop's work between two steps (a policy's forward pass)
SPIN_S = 1e-3

#: a pool that found its workers late in this many of the last 16 steps blocks for BLOCK_STEPS steps
LATE_LIMIT = 3
BLOCK_STEPS = 256

# slots of a worker's control row (int64); the caller writes the first cache line, the worker the
# second, so the two threads' stores do not share a line
C_POSTED, C_LO, C_HI, C_STOP, C_SPIN = 0, 1, 2, 3, 4  # range's generation, bounds; stop; cycles to spin
C_DONE, C_END, C_SLEEPING = 8, 9, 10  # generation finished; cycle count at its end; blocked in Python
C_WIDTH = 16


@intrinsic
def atomic_load(typingctx, arr, idx):
    """``arr[idx]`` (int64 array) loaded with acquire order."""
    sig = types.int64(arr, types.intp)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = builder.gep(ary.data, [args[1]])
        return builder.load_atomic(ptr, "acquire", 8)

    return sig, codegen


@intrinsic
def atomic_store(typingctx, arr, idx, val):
    """``arr[idx] = val`` (int64 array) stored with release order."""
    sig = types.void(arr, types.intp, types.int64)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = builder.gep(ary.data, [args[1]])
        builder.store_atomic(args[2], ptr, "release", 8)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def cycle_count(typingctx):
    """The CPU's time-stamp counter (cycles; ``cycles_per_second`` gives its rate)."""
    sig = types.int64()

    def codegen(context, builder, signature, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(64), []),
                                            "llvm.readcyclecounter")
        return builder.call(fn, [])

    return sig, codegen


@intrinsic
def spin_pause(typingctx):
    """The x86 ``pause`` hint of a spin-wait loop."""
    sig = types.void()

    def codegen(context, builder, signature, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), []), "llvm.x86.sse2.pause")
        builder.call(fn, [])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True)
def _cycles_now():
    return cycle_count()


@njit(cache=True, nogil=True)
def next_range(row, last):
    """A worker's wait for the range after generation ``last`` in its control row: spin for up to
    row[C_SPIN] cycles.  Returns the new generation (> 0; its bounds are row[C_LO], row[C_HI]),
    0 when none came (the worker then blocks in Python) or -1 on a stop request."""
    t0 = cycle_count()
    while True:
        if atomic_load(row, C_STOP) != 0:
            return -1
        g = atomic_load(row, C_POSTED)
        if g != last:
            return g
        if cycle_count() - t0 > atomic_load(row, C_SPIN):
            return 0
        spin_pause()


@njit(cache=True, nogil=True)
def finish_range(row, g):
    """Report generation g's range done in the worker's control row (its end's cycle count in
    row[C_END], then g in row[C_DONE], a release store after the range's writes)."""
    row[C_END] = cycle_count()
    atomic_store(row, C_DONE, g)


@njit(cache=True, nogil=True)
def wait_done(ctrl, w, g, spin_cycles):
    """Spin until worker w's row reports generation g finished (True) or ``spin_cycles`` pass
    (False); ``ctrl`` is the (workers, C_WIDTH) control table."""
    t0 = cycle_count()
    row = ctrl[w]
    while atomic_load(row, C_DONE) != g:
        if cycle_count() - t0 > spin_cycles:
            return False
        spin_pause()
    return True


_RATE = []


def cycles_per_second() -> float:
    """The time-stamp counter's rate (cycles/s), measured once per process over 20 ms."""
    if not _RATE:
        _cycles_now()
        t0, c0 = time.perf_counter(), _cycles_now()
        time.sleep(0.02)
        _RATE.append((_cycles_now() - c0) / (time.perf_counter() - t0))
    return _RATE[0]


def now_cycles() -> int:
    """The time-stamp counter, from Python."""
    return int(_cycles_now())


def _worker(row, cond, serve, args):
    """A worker thread: ``serve`` (compiled, GIL released) until it has spun row[C_SPIN] cycles
    without a range, then block on ``cond`` until the next range is posted; return on a stop
    request.  Each time it leaves ``serve`` it wakes a caller that gave up spinning for it."""
    while True:
        if serve(row, *args) < 0:
            return
        with cond:
            cond.notify_all()
            while row[C_POSTED] == row[C_DONE] and row[C_STOP] == 0:
                row[C_SLEEPING] = 1
                cond.wait()
            row[C_SLEEPING] = 0


class SpinPool:
    """Worker threads that step posted ranges of envs (see the module docstring).

    Under load (other processes on the same cores) spinning backfires: a spinning thread uses up
    its share of the core and is then descheduled just when its range arrives, while a blocked
    thread is woken first.  So when the calling thread found its workers late (not done within
    its spin) in ``LATE_LIMIT`` of the last 16 steps, the pool blocks instead of spinning for the
    next ``BLOCK_STEPS`` steps, then tries spinning again.

    Parameters
    ----------
    n_workers : int
        Threads besides the calling one.
    serve : numba dispatcher
        ``serve(row, *args)``, e.g. :func:`sc_gym.env.step.serve_envs`.
    args : tuple
        The arrays and scalars ``serve`` passes on to each range's step; the same every range.
    spin_s : float, optional
        Seconds a waiting thread spins before it blocks (default ``SPIN_S``; 0: block at once).
    """

    def __init__(self, n_workers: int, serve, args: tuple, spin_s: float = None):
        self.n_workers = int(n_workers)
        self.ctrl = np.zeros((self.n_workers, C_WIDTH), dtype=np.int64)
        self.rate = cycles_per_second()
        self.spin_cycles = int((SPIN_S if spin_s is None else spin_s) * self.rate)
        self.ctrl[:, C_SPIN] = self.spin_cycles
        self.cond = threading.Condition()
        self.generation = 0
        self.late = 0  # bit j: the wait of j steps ago found a worker late
        self.blocking_steps = 0  # steps left in the blocking mode
        self.pid = os.getpid()
        self.threads = [threading.Thread(target=_worker, args=(self.ctrl[w], self.cond, serve, args),
                                         name=f"sc_gym-core-{w}", daemon=True) for w in range(self.n_workers)]
        for t in self.threads:
            t.start()

    @property
    def blocking(self) -> bool:
        """True while the pool blocks instead of spinning (see the class docstring)."""
        return self.blocking_steps > 0

    def _spin_now(self) -> int:
        """Cycles a waiting thread spins this step: none while blocking."""
        return 0 if self.blocking else self.spin_cycles

    def post(self, bounds) -> int:
        """Hand worker w the range bounds[w] = (lo, hi); returns the cycle count at the post."""
        self.generation += 1
        spin = self._spin_now()
        for w, (lo, hi) in enumerate(bounds):
            row = self.ctrl[w]
            row[C_LO], row[C_HI], row[C_SPIN] = lo, hi, spin
            row[C_POSTED] = self.generation  # after the bounds: a worker that sees it sees them
        with self.cond:  # a worker blocks only under this lock, after it saw no new range
            if self.ctrl[:, C_SLEEPING].any():
                self.cond.notify_all()
        return now_cycles()

    def wait(self) -> int:
        """Wait for every worker's posted range; returns the cycle count when the last finished."""
        g = self.generation
        late = False
        spin = self._spin_now()
        for w in range(self.n_workers):
            if not wait_done(self.ctrl, w, g, spin):
                late = True
                with self.cond:  # the worker wakes us when it leaves its compiled loop
                    while self.ctrl[w, C_DONE] != g:
                        self.cond.wait(1e-4)
        self.record_wait(late)
        return int(self.ctrl[:, C_END].max())

    def record_wait(self, late: bool) -> None:
        """Count one step's wait (``late``: a worker was not done within the spin) towards the
        switch between spinning and blocking (see the class docstring)."""
        if self.blocking:
            self.blocking_steps -= 1
        else:
            self.late = ((self.late << 1) | bool(late)) & 0xFFFF
            if bin(self.late).count("1") >= LATE_LIMIT:
                self.blocking_steps, self.late = BLOCK_STEPS, 0

    def alive(self) -> bool:
        """False in a forked child (the threads stayed in the parent) or after :meth:`close`."""
        return self.pid == os.getpid() and all(t.is_alive() for t in self.threads)

    def close(self) -> None:
        """Stop and join the workers."""
        self.ctrl[:, C_STOP] = 1
        if self.pid != os.getpid():
            return
        with self.cond:
            self.cond.notify_all()
        for t in self.threads:
            if t is not threading.current_thread():  # a finalizer may run in any thread
                t.join()
