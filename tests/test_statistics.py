"""The evaluation's RL statistics (agents.evaluation.statistics, rliable) on a tiny synthetic suite with known
answers: IQM = the 25 %-trimmed mean over runs x episodes, P(improvement) = the fraction of
(agent run, episode, base run, episode) pairs the agent wins (ties half), CIs around the point."""

import numpy as np
import pytest
from scipy import stats

from agents.evaluation import statistics as st

SEEDS = list(range(1_000_000, 1_000_006))


def _rows(task="position", impact="cfm", randomized=1, agent_shift=-1.0, runs=3, rng=None):
    rng = rng or np.random.default_rng(0)
    base = 20.0 + rng.normal(0, 1.0, len(SEEDS))
    rows = [dict(task=task, impact=impact, randomized=randomized, controller="vsc_stabilizer", seed=s, cost=c)
            for s, c in zip(SEEDS, base)]
    rows += [dict(task=task, impact=impact, randomized=randomized, controller="lqr", seed=s, cost=c / 3)
             for s, c in zip(SEEDS, base)]
    for r in range(runs):
        noise = rng.normal(0, 0.2, len(SEEDS))
        rows += [dict(task=task, impact=impact, randomized=randomized, controller=f"agent:cfgA_seed{r}", seed=s,
                      cost=c + agent_shift + n) for s, c, n in zip(SEEDS, base, noise)]
    return rows


def _parse(line):
    cells = [c.strip() for c in line.strip("|").split("|")]
    iqm, lo, hi = (float(x) for x in cells[4].replace("[", "").replace("]", "").replace(",", "").split())
    return cells, iqm, lo, hi


def test_iqm_and_ci_of_a_configuration_over_its_seeds():
    rows = _rows()
    m = st.score_matrix(rows, "position", "cfm", 1, "agent:cfgA")
    assert m.shape == (3, 6)
    lines = st.rliable_section(rows, {"agent:cfgA": "vsc_stabilizer"})
    row = next(line for line in lines if "| agent:cfgA |" in line)
    cells, iqm, lo, hi = _parse(row)
    assert cells[3] == "3"
    assert iqm == pytest.approx(stats.trim_mean(m.ravel(), 0.25), rel=1e-3)
    assert lo <= iqm <= hi and lo > m.min() - 1e-9 and hi < m.max() + 1e-9 and hi > lo
    lqr = next(line for line in lines if "| lqr |" in line)  # the best classical controller is listed
    assert _parse(lqr)[1] == pytest.approx(stats.trim_mean(st.score_matrix(rows, "position", "cfm", 1, "lqr").ravel(),
                                                           0.25), rel=1e-3)


def test_relative_iqm_change_over_the_base():
    """IQM(agent) / IQM(base) - 1, independently from trimmed means; its CI brackets it."""
    rows = _rows(agent_shift=-4.0)
    line = next(x for x in st.rliable_section(rows, {"agent:cfgA": "vsc_stabilizer"}) if "| agent:cfgA |" in x)
    cell = line.split("|")[6]
    point = float(cell.split("%")[0])
    lo, hi = (float(v) for v in cell.split("[")[1].split("]")[0].split(","))
    a = st.score_matrix(rows, "position", "cfm", 1, "agent:cfgA")
    b = st.score_matrix(rows, "position", "cfm", 1, "vsc_stabilizer")
    want = 100 * (stats.trim_mean(a.ravel(), 0.25) / stats.trim_mean(b.ravel(), 0.25) - 1)
    assert point == pytest.approx(want, abs=0.06) and lo <= point <= hi and hi - lo > 0 and hi < 0


@pytest.mark.parametrize("shift, expected", [(-1.0, 1.0), (+5.0, 0.0)])
def test_probability_of_improvement_over_the_base(shift, expected):
    rows = _rows(agent_shift=shift)
    line = next(x for x in st.rliable_section(rows, {"agent:cfgA": "vsc_stabilizer"}) if "| agent:cfgA |" in x)
    p = float(line.split("|")[7].split()[0])
    a = st.score_matrix(rows, "position", "cfm", 1, "agent:cfgA")
    b = st.score_matrix(rows, "position", "cfm", 1, "vsc_stabilizer")
    # independent: per episode (task), the Mann-Whitney fraction of agent runs below base runs
    want = np.mean([np.mean([(x < y) + 0.5 * (x == y) for x in a[:, j] for y in b[:, j]]) for j in range(a.shape[1])])
    assert p == pytest.approx(want, abs=0.006) and p == pytest.approx(expected, abs=0.2)


def test_configurations_group_seeds_and_profiles_are_written(tmp_path):
    assert st.configuration("agent:sac_position_residual_seed3") == "agent:sac_position_residual"
    assert st.configuration("agent:plain") == "agent:plain" and st.configuration("lqr") == "lqr"
    rows = _rows() + _rows(impact="none")
    st.plot_profiles(rows, {"agent:cfgA": "vsc_stabilizer"}, tmp_path / "profiles.png")
    assert (tmp_path / "profiles.png").stat().st_size > 10_000
    st.plot_profiles([r for r in rows if not r["controller"].startswith("agent:")], {}, tmp_path / "none.png")
    assert not (tmp_path / "none.png").exists()


def test_cells_bootstrapped_in_two_processes_give_the_same_section():
    """rliable_section(workers=2) runs its cells in a process pool: every bootstrap is seeded, so
    the lines are identical to the serial run's, in the same order."""
    rng = np.random.default_rng(3)
    rows = (_rows(impact="cfm", rng=rng) + _rows(impact="none", rng=rng) + _rows(impact="gmb", randomized=0, rng=rng)
            + _rows(task="speed", impact="cfm", rng=rng))
    bases = {"agent:cfgA": "vsc_stabilizer"}
    serial = st.rliable_section(rows, bases)
    assert st.rliable_section(rows, bases, workers=2) == serial
    assert sum(line.startswith("| ") and "agent:cfgA" in line for line in serial) == 4
