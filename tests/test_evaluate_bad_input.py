"""``sc-gym evaluate`` on bad input and faults (issue 18; docs/architecture.md, "Bad input"): every
argument is checked before anything is written, so a rejected run is one line, exit code 2, no
traceback, and leaves an existing folder byte for byte as it was (a new path absent); ``--resume``
re-runs the damaged rows of metrics.csv and says so; a second run of a folder is refused while
the first holds its lock; the last line and summary.md say no more than happened."""

import fcntl
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from agents.evaluation import suite_run
from sc_gym.apps import cli

ROOT = Path(__file__).resolve().parents[1]
SPEED_AGENT = ROOT / "agents" / "pretrained" / "ppo_speed_pure_seed0"
#: the tiny suite: one cell pair (nominal + 1 randomized seed) of pid, no agents (2 episodes, seconds)
TINY = ["evaluate", "--tasks", "position", "--impacts", "none", "--seeds", "1", "--controllers", "pid", "--agents",
        "--workers", "1", "--no-progress"]


def _evaluate(argv, capsys):
    """Run ``sc-gym`` in this process: (exit code, stdout, stderr)."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def _snapshot(folder: Path) -> dict:
    """Every file under ``folder`` (hidden ones too): relative path -> bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A finished tiny run's folder and its last line."""
    out = tmp_path_factory.mktemp("done") / "R"
    try:
        code = cli.main(TINY + ["--out", str(out)])
    except SystemExit as exc:
        code = exc.code
    assert code == 0
    return out


@pytest.fixture
def copy(done, tmp_path):
    out = tmp_path / "R"
    shutil.copytree(done, out)
    return out


# (extra arguments after TINY, a substring of the one-line message)
BAD = [
    (["--workers", "0"], "--workers 0: must be >= 1"),
    (["--workers", "-3"], "--workers -3: must be >= 1"),
    (["--seeds", "0"], "--seeds 0: must be >= 1"),
    (["--seeds", "abc"], "argument --seeds: invalid int value: 'abc'"),
    (["--seeds", "1000000000"], "of memory (1000000001 episodes"),  # 1 entry x 1 impact x (1 nominal + N seeds)
    (["--controllers", "nosuch"], "--controllers: unknown ['nosuch']"),
    (["--controllers", "pid", "vsc_speed"], "vsc_speed is a speed-task controller, and --tasks is position: it would not run"),
    (["--agents", "/nonexistent/agent"], "--agents: /nonexistent/agent is not an agent folder"),
    (["--agents", str(SPEED_AGENT)], "is a speed-task agent, and --tasks is position: it would not run"),
    (["--tasks", "position", "position"], "--tasks: ['position'] given more than once"),
    (["--impacts", "none", "none"], "--impacts: ['none'] given more than once"),
    (["--tasks"], "nothing to run: --tasks is empty"),
    (["--impacts"], "nothing to run: --impacts is empty"),
    (["--controllers"], "nothing to run: --tasks position has no controller (--controllers given empty) and no agent"),
    (["--tasks", "torque"], "argument --tasks: invalid choice: 'torque'"),
]


@pytest.mark.parametrize("extra, message", BAD, ids=[" ".join(a) or "empty" for a, _ in BAD])
def test_bad_argument_is_one_line_and_changes_nothing(extra, message, copy, tmp_path, capsys):
    """An existing run's folder stays byte for byte (metrics.csv is not cut to its header, as
    ``--workers 0`` did), and a new path is not created."""
    before = _snapshot(copy)
    for out in (copy, tmp_path / "new" / "R"):
        code, _, err = _evaluate(TINY + extra + ["--out", str(out)], capsys)
        assert code == 2, err
        assert "Traceback" not in err
        lines = err.strip().splitlines()
        assert message in lines[-1], lines[-1]
        assert all(line.startswith(("usage:", " ")) or line == lines[-1] for line in lines)
    assert _snapshot(copy) == before
    assert not (tmp_path / "new").exists()


def test_memory_refusal_says_its_estimate(tmp_path, capsys):
    code, _, err = _evaluate(TINY + ["--seeds", "1000000000", "--out", str(tmp_path / "R")], capsys)
    assert code == 2
    assert "TB of memory" in err and "is available: at most --seeds " in err and "years on 1 core" in err
    assert not (tmp_path / "R").exists()


def test_resume_of_a_new_path_or_another_suite_is_refused(copy, tmp_path, capsys):
    before = _snapshot(copy)
    code, _, err = _evaluate(TINY + ["--seeds", "2", "--resume", "--out", str(copy)], capsys)
    assert code == 2
    assert "another suite" in err and "seeds" in err and "Traceback" not in err
    assert _snapshot(copy) == before
    code, _, err = _evaluate(TINY + ["--resume", "--out", str(tmp_path / "new")], capsys)
    assert code == 2 and "has no suite.json" in err
    assert not (tmp_path / "new").exists()
    (copy / "suite.json").write_bytes(b"\x00\xff not json")
    before = _snapshot(copy)
    code, _, err = _evaluate(TINY + ["--resume", "--out", str(copy)], capsys)
    assert code == 2 and "suite.json is damaged (not JSON" in err and "Traceback" not in err
    assert _snapshot(copy) == before


@pytest.mark.parametrize("where", ["file", "under a file", "deep under a file"])
def test_out_that_cannot_be_a_folder(where, tmp_path, capsys):
    f = tmp_path / "a_file"
    f.write_bytes(b"not a folder\n")
    out = {"file": f, "under a file": f / "R", "deep under a file": f / "x" / "y" / "R"}[where]
    code, _, err = _evaluate(TINY + ["--out", str(out)], capsys)
    assert code == 2 and "Traceback" not in err
    assert ("is a file, not a folder" in err) and str(f) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"] and f.read_bytes() == b"not a folder\n"


def _damage(path: Path, how: str) -> str:
    """Damage the last data row of metrics.csv; the reason the resume reports."""
    text = path.read_text(encoding="utf-8")
    head, *rows = text.splitlines(keepends=True)
    last = rows[-1].rstrip("\r\n")
    cells = last.split(",")
    if how == "cut inside the last field":  # a hard kill while the row was written
        path.write_text(head + "".join(rows[:-1]) + last[:-2], encoding="utf-8")
        return "cut short (the file ends inside it)"
    if how == "non-numeric cell":
        cells[5] = "abc"
        why = "'cost' = 'abc' is not a number"
    elif how == "missing field":
        del cells[7]
        why = "23 fields, not 24"
    elif how == "non-integer seed":
        cells[4] = "1e6x"
        why = "'seed' = '1e6x' is not an integer"
    else:  # "binary junk"
        path.write_bytes((head + "".join(rows[:-1])).encode() + b"\x00\xff\xfe,\x00\r\n")
        return "fields, not 24"
    path.write_text(head + "".join(rows[:-1]) + ",".join(cells) + "\r\n", encoding="utf-8")
    return why


@pytest.mark.parametrize("how", ["cut inside the last field", "non-numeric cell", "missing field", "non-integer seed",
                                 "binary junk"])
def test_resume_reruns_damaged_rows_and_says_so(how, done, copy, capsys, monkeypatch):
    """The damaged row's episode runs again (and only it), the resume says what it dropped and why,
    and the finished file is the uninterrupted run's, byte for byte."""
    why = _damage(copy / "metrics.csv", how)
    assert len(suite_run.read_rows(copy / "metrics.csv")) == 1  # no int()/float() traceback
    ran = []
    real = suite_run.run_episode_job
    monkeypatch.setattr(suite_run, "run_episode_job", lambda job: ran.append(job) or real(job))
    code, out, err = _evaluate(TINY + ["--resume", "--out", str(copy)], capsys)
    assert code == 0, err
    line = [ln for ln in out.splitlines() if ln.startswith("--resume:")]
    assert len(line) == 1 and "kept 1 rows, dropped 1 to run again (line 3)" in line[0] and why in line[0], out
    assert sum(len(j.seeds) for j in ran) == 1
    assert (copy / "metrics.csv").read_bytes() == (done / "metrics.csv").read_bytes()


def test_scan_rows_names_each_damage(tmp_path):
    from agents.evaluation.report import CSV_COLUMNS

    good = ["position", "none", "0", "pid", "1000000", "24.1", "", *["0.5"] * 16, "1000"]
    assert len(good) == len(CSV_COLUMNS)
    rows = [good, good, [*good[:2], "2", *good[3:]], [*good[:2], "1", good[3], "1000002", "nan", *good[6:]], [*good[:4], "1000001", "", *good[6:]]]
    p = tmp_path / "metrics.csv"
    p.write_text("\r\n".join([",".join(CSV_COLUMNS)] + [",".join(r) for r in rows]) + "\r\n", encoding="utf-8")
    kept, dropped = suite_run.scan_rows(p)
    assert [r["seed"] for r in kept] == [1000000, 1000002]  # the nan cost is a number (an episode may have one)
    assert dropped == [(3, "a second row of the same episode"), (4, "'randomized' = 2: must be 0 or 1"),
                       (6, "'cost' is empty")]
    p.write_text("not,the,header\r\n" + ",".join(good) + "\r\n", encoding="utf-8")
    assert suite_run.scan_rows(p) == ([], [(2, "the header is not metrics.csv's columns")])


def test_a_second_run_of_a_locked_folder_is_refused(copy, capsys):
    """The lock is held from this process (another open file description, as another process
    would); the run is refused in one line and changes nothing; released, the run starts."""
    before = _snapshot(copy)
    fd = os.open(copy / ".evaluate.lock", os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        code, _, err = _evaluate(TINY + ["--out", str(copy)], capsys)
        assert code == 2 and "Traceback" not in err
        assert "another sc-gym evaluate run" in err.strip().splitlines()[-1] and "is writing there" in err
        assert _snapshot(copy) == before
    finally:
        os.close(fd)
    code, _, err = _evaluate(TINY + ["--out", str(copy)], capsys)
    assert code == 0, err


def test_the_lock_dies_with_its_process(copy, capsys):
    lock = copy / ".evaluate.lock"
    holder = subprocess.Popen([sys.executable, "-c", (
        "import fcntl, os, sys, time\n"
        f"fd = os.open({str(lock)!r}, os.O_RDWR)\n"
        "fcntl.flock(fd, fcntl.LOCK_EX); os.ftruncate(fd, 0); os.write(fd, str(os.getpid()).encode())\n"
        "print('locked', flush=True); time.sleep(120)\n")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        before = _snapshot(copy)
        code, _, err = _evaluate(TINY + ["--out", str(copy)], capsys)
        assert code == 2 and f"another sc-gym evaluate run (pid {holder.pid}) is writing there" in err
        assert _snapshot(copy) == before
    finally:
        holder.kill()
        holder.wait()
    code, _, err = _evaluate(TINY + ["--out", str(copy)], capsys)
    assert code == 0, err


def test_last_line_and_summary_say_only_what_happened(copy, capsys):
    """No agents: no episodes.png nor profiles.png, and the last line does not list them; the
    previous run's episodes.png (a started run owns the folder) is gone; summary.md names only the
    impact model that ran."""
    (copy / "episodes.png").write_bytes(b"an older run's plot")
    code, out, err = _evaluate(TINY + ["--out", str(copy)], capsys)
    assert code == 0, err
    last = out.strip().splitlines()[-1]
    listed = [Path(p.strip()) for p in last.split("->")[1].split(",")]
    assert [p.name for p in listed] == ["metrics.csv", "suite.json", "summary.md", "cost.png"]
    assert all(p.is_file() for p in listed)
    assert sorted(p.name for p in copy.iterdir()) == [".evaluate.lock", "cost.png", "metrics.csv", "suite.json",
                                                       "summary.md"]
    summary = (copy / "summary.md").read_text(encoding="utf-8")
    assert "impact none × nominal" in summary and "N = 1 seed from" in summary
    assert not any(i in summary for i in ("gmb", "cfm", "speed task"))
