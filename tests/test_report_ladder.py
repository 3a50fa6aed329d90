"""summary.md's classical ladder (agents.evaluation.report.ladder_section): sorted by nominal cost,
randomized means over the seeds every controller ran, agents left out."""

from agents.evaluation.report import ladder_section


def _row(who, randomized, seed, cost, gap=""):
    return dict(task="position", impact="none", randomized=str(randomized), controller=who, seed=str(seed),
                cost=str(cost), optimality_gap=str(gap))


def test_ladder_sorted_and_on_common_seeds():
    rows = [_row("slow", 0, 1000000, 2.0, 1.0), _row("fast", 0, 1000000, 1.0, 0.5),
            _row("agent:x", 0, 1000000, 0.1, 0.05),
            # "fast" ran seeds 0-2, "slow" only 0-1: the randomized means use seeds 0 and 1
            _row("fast", 1, 1000000, 1.0, 0.5), _row("fast", 1, 1000001, 3.0), _row("fast", 1, 1000002, 100.0),
            _row("slow", 1, 1000000, 4.0, 2.0), _row("slow", 1, 1000001, 6.0)]
    lines = ladder_section(rows)
    table = [l for l in lines if l.startswith("| ")]
    assert table[0] == "| controller | none (2 seeds) |"
    assert table[1] == "| fast | 1.000 (0.50) / 2.000 (0.50) |"  # mean of 1 and 3; the gap of the one solved draw
    assert table[2] == "| slow | 2.000 (1.00) / 5.000 (2.00) |"
    assert not any("agent:" in l for l in lines)
