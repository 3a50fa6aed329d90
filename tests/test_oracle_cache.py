"""The cached v1 oracle solutions (``results/oracle/``, docs/oracle.md): each one's currents, replayed
open-loop in the env of its cell (nominal or the randomized draw of its evaluation seed), give the
cost and reward terms the cache records; the summary's optimality-gap section reports them per cell."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents.oracle.cache import CACHE_DIR, rig_hash
from agents.oracle.episodes import replay
from agents.evaluation.report import optimality_section

import sc_gym

V1 = sorted(p for p in CACHE_DIR.glob(f"*_v1_{rig_hash(sc_gym.load_rig())}.json"))


def test_every_cell_has_nominal_and_three_randomized_draws():
    """Eight nominal cells and at least the first three evaluation seeds of each (issue: >= 3 a cell)."""
    cells = {}
    for p in V1:
        rec = json.loads(p.read_text())
        cells.setdefault((rec["task"], rec["impact"]), set()).add(rec["seed"])
    assert len(cells) == 8
    for cell, seeds in cells.items():
        assert None in seeds, cell
        assert {1_000_000, 1_000_001, 1_000_002} <= seeds, (cell, sorted(s for s in seeds if s is not None))


@pytest.mark.parametrize("path", [p for p in V1 if "_seed" in p.name], ids=lambda p: p.name.split("_lab")[0])
def test_randomized_solution_replays_to_its_cost(path):
    """The open-loop replay in the env of the seed's draw: the recorded cost (the env is
    deterministic given the seed), and the replay beats the cell's recorded classical warm start."""
    rec = json.loads(path.read_text())
    assert rec["reward_version"] == "v1" and rec["seed"] >= 1_000_000
    rep = replay(rec["task"], rec["impact"], rec["seed"], rec["u_A"], "v1")
    assert not rep["diverged"]
    assert rep["cost"] == pytest.approx(rec["cost"], rel=1e-9, abs=1e-12)
    for name, t in rec["terms"].items():
        assert rep["terms"][name] == pytest.approx(t, rel=1e-9, abs=1e-12), name
    assert math.isfinite(rec["cost"]) and all(rec["cost"] < c["cost"] for c in rec["classical"].values())
    assert np.max(np.abs(rec["u_A"])) <= 20.0 + 1e-9  # the current limit


def test_optimality_section_means_over_the_solved_draws():
    """Per cell: the nominal gap, then the mean gap over the draws that have one, and their count."""
    rows = [dict(task="speed", impact="none", randomized="0", controller="c", seed="1000000", cost="4.0",
                 optimality_gap="2.0"),
            dict(task="speed", impact="none", randomized="1", controller="c", seed="1000000", cost="3.0",
                 optimality_gap="1.5"),
            dict(task="speed", impact="none", randomized="1", controller="c", seed="1000001", cost="5.0",
                 optimality_gap="2.5"),
            dict(task="speed", impact="none", randomized="1", controller="c", seed="1000002", cost="9.0",
                 optimality_gap="")]
    text = "\n".join(optimality_section(rows))
    assert "| oracle cost | 2 / 2 (2) |" in text  # 4/2; the draws' oracle costs 3/1.5 and 5/2.5
    assert "| c | 2.00 / 2.00 (2) |" in text


def test_oracle_resume_skips_the_cached_cells(tmp_path, monkeypatch, capsys):
    """``sc-gym oracle --seeds N --resume`` solves only the cells with no cached solution."""
    import sc_gym.apps.commands.oracle as command
    from agents.oracle.cache import cache_path

    solved = []
    monkeypatch.setattr(command, "solve_cell", lambda task, impact, seed, **kw: solved.append(seed))
    cached = cache_path("speed", "none", 1_000_001, tmp_path)
    cached.write_text(json.dumps({"cost": 2.5}))
    assert command.main(["--task", "speed", "--impact", "none", "--seeds", "3", "--resume", "--out", str(tmp_path)]) == 0
    assert solved == [1_000_000, 1_000_002]
    assert "speed/none/1000001: cached" in capsys.readouterr().out
    solved.clear()
    assert command.main(["--task", "speed", "--impact", "none", "--seeds", "3", "--out", str(tmp_path)]) == 0
    assert solved == [1_000_000, 1_000_001, 1_000_002]  # without --resume every cell is solved again
