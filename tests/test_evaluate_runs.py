"""A long evaluation loses nothing (docs/agents.md, agents.evaluation.suite_run): rows are flushed as episodes
finish, ``--resume`` completes an interrupted run to the very file an uninterrupted run writes,
Ctrl-C stops the run and its workers within seconds, and a bad argument writes nothing."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sc_gym.apps.commands import evaluate as ev
from agents.evaluation import suite_run

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--tasks", "position", "--impacts", "none", "gmb", "--seeds", "2", "--controllers", "lqr", "pid",
         "--agents", "--no-progress"]


def _data_rows(path: Path) -> int:
    return max(len(path.read_text().splitlines()) - 1, 0) if path.is_file() else 0


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    assert ev.main(SMALL + ["--out", str(out), "--workers", "1"]) == 0
    return out


def test_resume_completes_an_interrupted_run_to_the_same_files(full_run, tmp_path, monkeypatch):
    """Keep the header and 3 of the 12 episodes (what an interruption leaves), resume: only the 9
    missing episodes run (a cell's job holds only its missing seeds), and metrics.csv and summary.md equal the uninterrupted run's bytes."""
    out = tmp_path / "resumed"
    shutil.copytree(full_run, out)
    lines = (out / "metrics.csv").read_text().splitlines()
    assert len(lines) == 13
    (out / "metrics.csv").write_text("\n".join([lines[0], lines[5], lines[2], lines[9]]) + "\n")
    (out / "summary.md").unlink()
    ran = []
    real = suite_run.run_episode_job
    monkeypatch.setattr(suite_run, "run_episode_job", lambda job: ran.append(job) or real(job))
    assert ev.main(SMALL + ["--out", str(out), "--workers", "1", "--resume"]) == 0
    assert sum(len(job.seeds) for job in ran) == 9  # only the missing seeds of each cell
    for name in ("metrics.csv", "summary.md"):
        assert (out / name).read_bytes() == (full_run / name).read_bytes(), name


def test_resume_of_another_suite_is_refused(full_run, tmp_path, capsys):
    out = tmp_path / "other"
    shutil.copytree(full_run, out)
    before = (out / "metrics.csv").read_bytes()
    with pytest.raises(SystemExit) as exc:
        ev.main([a if a != "2" else "3" for a in SMALL] + ["--out", str(out), "--resume"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "another suite" in err and "seeds" in err
    assert (out / "metrics.csv").read_bytes() == before  # nothing lost or changed


def test_bad_agents_path_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        ev.main(["--agents", str(tmp_path / "missing"), "--out", str(out), "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("sc-gym evaluate: error: --agents:") and "missing is not an agent folder" in err[-1]
    assert not out.exists()


def _as_from_a_shell() -> None:
    """The child's SIGINT as a shell leaves it: default action, not blocked. Signal dispositions and
    masks are inherited through fork and exec, so a test process that ignores or blocks SIGINT
    (a library's doing, in the suite's worker) would otherwise hand that on and the run would never
    see the Ctrl-C this test sends."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_stops_run_and_workers_and_keeps_rows(tmp_path):
    """SIGINT to the run's process group (what Ctrl-C sends): the run ends within seconds with code
    130, no process of it is left, and the finished episodes are in metrics.csv."""
    out = tmp_path / "interrupted"
    args = [sys.executable, "-m", "agents.evaluate", "--tasks", "position", "--impacts", "none", "cfm", "--seeds", "8",
            "--controllers", "vsc", "lqr", "pid", "--agents", "--workers", "2", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(args, cwd=ROOT, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_as_from_a_shell)
    deadline = time.time() + 240
    while _data_rows(out / "metrics.csv") < 3 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    kept_before = _data_rows(out / "metrics.csv")
    t0 = time.time()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=15)
    assert proc.returncode == 130 and time.time() - t0 < 10, (proc.returncode, err[-2000:])
    assert "interrupted" in err and "--resume" in err
    left = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert not left, f"processes of the run still alive: {left}"
    kept = _data_rows(out / "metrics.csv")
    assert kept_before <= kept < 3 * 2 * 9
    assert len(suite_run.read_rows(out / "metrics.csv")) == kept
