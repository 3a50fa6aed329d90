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


def test_agents_on_the_ladder_show_the_median_seed_beside_the_controllers():
    from agents.evaluation.report import agents_ladder_section

    rows = [_row("mpc", 0, 1000000, 1.0, 1.0), _row("mpc", 1, 1000000, 2.0, 1.0)]
    for seed, (nom, rnd) in enumerate([(1.5, 2.5), (1.1, 2.2), (9.0, 9.0)]):  # median seed: 1.5 / 2.5
        rows += [_row(f"agent:cfg_seed{seed}", 0, 1000000, nom, nom), _row(f"agent:cfg_seed{seed}", 1, 1000000, rnd, rnd / 2)]
    rows.append(_row("agent:cfg_seed0", 1, 1000001, 100.0))  # a seed mpc did not run: left out
    table = [l for l in agents_ladder_section(rows) if l.startswith("| ")]
    assert table[0] == "| entry | none (1 seeds) |"
    assert table[1] == "| mpc | 1.000 (1.00) / 2.000 (1.00) |"
    assert table[2] == "| cfg (3 seeds, median) | 1.500 (1.50) / 2.500 (1.25) |"
    assert agents_ladder_section([r for r in rows if not r["controller"].startswith("agent:")]) == []


def test_fine_tuned_seeds_are_compared_with_their_own_start():
    from agents.evaluation.report import start_section

    rows = []
    for who, costs in [("agent:ft_seed0", (1.0, 2.0)), ("agent:ft_start_seed0", (1.0, 2.0)),
                       ("agent:ft_seed1", (0.9, 2.1)), ("agent:ft_start_seed1", (1.0, 2.0)),
                       ("agent:ft_seed2", (0.9, 1.8)), ("agent:ft_start_seed2", (1.0, 2.0))]:
        rows += [_row(who, 0, 1000000, costs[0]), _row(who, 1, 1000000, costs[1])]
    table = {l.split(" | ")[0][2:]: l for l in start_section(rows) if l.startswith("| ft")}
    assert table["ft_seed0"].endswith("| same (not learned) |")
    assert table["ft_seed1"].endswith("| no |") and "-10.00% / +5.00%" in table["ft_seed1"]
    assert table["ft_seed2"].endswith("| yes |")
    assert start_section([r for r in rows if "start" not in r["controller"]]) == []
