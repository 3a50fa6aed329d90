"""The spin-then-block hand-off of the env core's threads (``sc_gym.env.handoff``): every posted range
is stepped exactly once by its worker, whether the worker was spinning or blocked, and a pool
stops cleanly; the env core's parallel step gives the same numbers on the spinning pool, on the
blocking thread pool and on one thread."""

import os
import threading

import numpy as np
import pytest
from numba import njit

from sc_gym.env import handoff

pytestmark = pytest.mark.skipif(not handoff.SUPPORTED, reason="the spinning hand-off is x86-64 only")


@njit(cache=True, nogil=True)
def _serve_count(row, x, calls, busy_cycles):
    """A worker that adds 1 to x[lo:hi] for each posted range, after ``busy_cycles`` of waiting
    (a late worker when > 0): the pattern of ``serve_envs``."""
    last = handoff.atomic_load(row, handoff.C_DONE)
    while True:
        g = handoff.next_range(row, last)
        if g <= 0:
            return g
        t1 = handoff.cycle_count()
        while handoff.cycle_count() - t1 < busy_cycles:
            handoff.spin_pause()
        for i in range(row[handoff.C_LO], row[handoff.C_HI]):
            x[i] += 1.0
        calls[0] += 1
        handoff.finish_range(row, g)
        last = g


@pytest.mark.parametrize("spin_s", [1e-3, 0.0])  # spinning workers; workers that block after each range
def test_every_posted_range_is_stepped_once(spin_s):
    n, rounds, workers = 1000, 300, 2
    x = np.zeros(n)
    calls = [np.zeros(1, dtype=np.int64) for _ in range(workers)]
    # one count array per worker: each worker's own calls, the ranges disjoint
    pools = [handoff.SpinPool(1, _serve_count, (x, calls[w], 0), spin_s=spin_s) for w in range(workers)]
    try:
        for r in range(rounds):
            for w, pool in enumerate(pools):
                lo = (r * 7 + w * n // 2) % (n // 2)
                pool.post([(lo, lo + n // 2)])
            for pool in pools:
                pool.wait()
            if spin_s == 0.0 and r % 50 == 0:
                threading.Event().wait(2e-3)  # let the workers block, so the next post must wake them
    finally:
        for pool in pools:
            pool.close()
    assert [int(c[0]) for c in calls] == [rounds, rounds]
    # independent count: the ranges each round covered
    expect = np.zeros(n)
    for r in range(rounds):
        for w in range(workers):
            lo = (r * 7 + w * n // 2) % (n // 2)
            expect[lo:lo + n // 2] += 1.0
    np.testing.assert_array_equal(x, expect)
    assert not any(t.is_alive() for p in pools for t in p.threads)


def test_late_waits_switch_the_pool_to_blocking_and_back(monkeypatch):
    """LATE_LIMIT late waits among the last 16 steps switch the pool to blocking for BLOCK_STEPS
    steps (the behaviour under load), then it spins again; waits that were on time never do."""
    monkeypatch.setattr(handoff, "BLOCK_STEPS", 5)
    pool = handoff.SpinPool(1, _serve_count, (np.zeros(1), np.zeros(1, dtype=np.int64), 0))
    try:
        modes = []
        for late in [True, False] * 8 + [False] * 4:  # 1 late in 2: the 3rd late wait switches
            pool.record_wait(late)
            modes.append(pool.blocking)
        assert modes[:4] == [False] * 4 and modes[4] is True  # lates at steps 0, 2, 4
        assert modes[4:10] == [True] * 5 + [False]  # the next 5 steps block, then it spins again
        for _ in range(40):  # on time: no switch
            pool.record_wait(False)
        assert not pool.blocking
        for _ in range(15):  # 2 late waits in 16 stay below LATE_LIMIT = 3
            pool.record_wait(False)
        pool.record_wait(True)
        pool.record_wait(True)
        assert not pool.blocking
    finally:
        pool.close()


def test_a_late_worker_switches_the_pool_to_blocking():
    """A worker whose ranges take 20 ms, 200x the caller's 0.1 ms spin: the caller's waits are
    late and the pool goes blocking; every range is still stepped once."""
    x = np.zeros(10)
    calls = np.zeros(1, dtype=np.int64)
    busy = int(0.02 * handoff.cycles_per_second())
    pool = handoff.SpinPool(1, _serve_count, (x, calls, busy), spin_s=1e-4)
    try:
        seen = []
        for _ in range(16):
            pool.post([(0, 10)])
            pool.wait()
            seen.append(pool.blocking)
    finally:
        pool.close()
    assert any(seen)
    assert int(calls[0]) == 16
    np.testing.assert_array_equal(x, np.full(10, 16.0))


def test_close_stops_blocked_and_spinning_workers():
    x = np.zeros(4)
    calls = np.zeros(1, dtype=np.int64)
    for spin_s in (10.0, 0.0):  # still spinning at the close; blocked at the close
        pool = handoff.SpinPool(2, _serve_count, (x, calls, 0), spin_s=spin_s)
        threading.Event().wait(0.05)
        pool.close()
        assert not any(t.is_alive() for t in pool.threads)
        assert not pool.alive()


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_forked_child_sees_the_pool_as_dead_and_the_core_makes_a_new_one():
    """Threads do not survive a fork (``AsyncVectorEnv``'s workers): the child's env core must make
    its own workers, and its step must equal the parent's."""
    import multiprocessing as mp

    import gymnasium as gym

    import sc_gym
    from sc_gym.env import core as cm

    n = 2 * cm.MIN_ENVS_PER_THREAD
    venv = gym.make_vec(sc_gym.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", tau_end=1.0)
    venv.reset(seed=0)
    a = np.full((n, 1), 0.3, dtype=np.float32)
    venv.step(a)  # the parent's pool exists
    core = venv.unwrapped._core
    threads_before = core._pool_size
    state0 = core.state.copy()
    ctx = mp.get_context("fork")
    q = ctx.Queue()

    def child():
        alive = core._pool.alive() if core._pool is not None else None
        obs, *_ = venv.step(a)
        q.put((alive, obs))

    p = ctx.Process(target=child)
    p.start()
    alive, obs_child = q.get(timeout=120)
    p.join(timeout=60)
    assert p.exitcode == 0
    if threads_before >= 2:
        assert alive is False
    core.state[:] = state0
    obs_parent, *_ = venv.step(a)
    np.testing.assert_array_equal(obs_child, obs_parent)
    venv.close()
