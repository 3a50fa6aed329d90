"""The command-line test table (issue 18; docs/architecture.md, "Bad input"): for every command, bad
argument vectors (missing, unknown, wrong type, out of range, a path that is a file / a folder /
absent / under a file, conflicting options, empty lists), each checked for exit code 2, its
message, no traceback, one line on stderr, and nothing written or changed in the working folder.

The commands' work (training, sweeps, solves, the paper, the demo, the evaluation's episodes) is
replaced by a guard that fails the test, so a bad argument that reaches it is caught (and nothing
heavy runs); ``sc-gym evaluate``'s own table is tests/test_evaluate_bad_input.py, the numbers of
train/oracle/sweep/tune tests/test_loaders_bad_input.py.  A few real processes (one per entry
module) prove that no traceback reaches a user."""

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from argv_work import expand, make_paths, snapshot
from sc_gym.apps import cli

ROOT = Path(__file__).resolve().parents[1]
CONFIG = str(ROOT / "configs" / "agents" / "ppo_position.yaml")  # name ppo_position_residual, algo ppo
SAC = str(ROOT / "configs" / "agents" / "sac_position.yaml")


class ReachedTheWork(AssertionError):
    pass


def _guard(name):
    def reached(*args, **kwargs):
        raise ReachedTheWork(f"a bad argument reached {name}")

    return reached


@pytest.fixture
def work(tmp_path, monkeypatch):
    """The working folder (the cwd, so the default --out paths land in it): a text file, a folder
    with a previous output, a run folder whose validation curve is fine; the commands' work guarded."""
    make_paths(tmp_path)
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    (tmp_path / "oracle_out").mkdir()
    (tmp_path / "oracle_out" / "position_none_nominal_lab_v1_x.json").mkdir()
    for name, body in {"ok_seed0": "env_steps,mean_cost\n0,2.0\n100,1.0\n",
                       "other_seed1": "env_steps,mean_cost\n5,2.0\n",
                       "other_seed2": "env_steps,mean_cost\n7,2.0\n",
                       "nocol_seed0": "steps,cost\n0,1\n",
                       "text_seed0": "env_steps,mean_cost\n0,abc\n",
                       "short_seed0": "env_steps,mean_cost\n0\n",
                       "empty_seed0": "env_steps,mean_cost\n",
                       "binary_seed0": None}.items():
        (tmp_path / name / "validation").mkdir(parents=True)
        path = tmp_path / name / "validation" / "costs.csv"
        path.write_bytes(b"\xff\xfe\x00\x81" * 8) if body is None else path.write_text(body)
    import optuna
    import agents.training.curves as curves
    import agents.training.sweep as lib_sweep
    import sc_gym.apps.commands.evaluate as evaluate
    import sc_gym.apps.commands.oracle as oracle
    import sc_gym.apps.commands.train as train
    import sc_gym.apps.demo as demo
    import sc_gym.apps.paper as paper

    for module, name in ((train, "train"), (lib_sweep, "run_jobs"), (oracle, "solve_cell"), (paper, "reproduce"),
                         (demo, "print_demo"), (evaluate, "_make_folder"), (evaluate, "run_episodes"),
                         (optuna, "create_study"), (curves, "plot_learning_curves")):
        monkeypatch.setattr(module, name, _guard(f"{module.__name__}.{name}"))
    monkeypatch.chdir(tmp_path)
    return tmp_path



def _expand(argv, work: Path):
    return expand(argv, work, {"{oracle_out}": "oracle_out", "{dangling}": "dangling"})


def _run(entry, argv, capsys):
    """(exit code, stdout, stderr) of ``entry(argv)`` in this process."""
    try:
        code = entry(argv)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def _tune(argv):
    return importlib.import_module("sc_gym.apps.commands.tune").main(argv)


def _paper(argv):
    return importlib.import_module("sc_gym.apps.paper").main(argv)


def _demo(argv):
    return importlib.import_module("sc_gym.apps.demo").main(argv)


def _curves(argv):
    return importlib.import_module("agents.training.curves").main(argv)


# (command, argv after the command, a substring of the one error line); {file} a text file,
# {dir} a folder with an old output, {absent} a path that does not exist, {under} a path under a file
TRAIN = [
    ([], "the following arguments are required: --algo, --config"),
    (["--algo", "ppo"], "the following arguments are required: --config"),
    (["--algo", "a2c", "--config", CONFIG], "argument --algo: invalid choice: 'a2c'"),
    (["--algo", "ppo", "--config", CONFIG, "--bogus"], "unrecognized arguments: --bogus"),
    (["--algo", "ppo", "--config", CONFIG, "extra"], "unrecognized arguments: extra"),
    (["--algo", "ppo", "--config", CONFIG, "--seed", "abc"], "argument --seed: 'abc': must be a whole number >= 0"),
    (["--algo", "ppo", "--config", CONFIG, "--seed", "1e3"], "argument --seed: '1e3': must be a whole number >= 0"),
    (["--algo", "ppo", "--config", CONFIG, "--total-steps", "0"], "argument --total-steps: 0: must be a whole number >= 1"),
    (["--algo", "ppo", "--config", CONFIG, "--total-steps", "nan"], "argument --total-steps: 'nan': must be a whole"),
    (["--algo", "ppo", "--config", CONFIG, "--seed", "99999999999999999999"], "seed = 99999999999999999999 with n_envs = 32"),
    (["--algo", "ppo", "--config", "{absent}"], "agent config not found"),
    (["--algo", "ppo", "--config", "{dir}"], "is a directory; give a YAML file"),
    (["--algo", "ppo", "--config", "{file}"], "must hold a mapping of fields, got str"),
    (["--algo", "ppo", "--config", "{under}"], "agent config not found"),
    (["--algo", "ppo", "--config", ""], "argument --config: '': an empty path"),
    (["--algo", "ppo", "--config", "/dev/zero"], "agent config file /dev/zero is not a regular file"),  # was MemoryError
    (["--algo", "ppo", "--config", CONFIG, "--out", "{loop}"], "--out {loop}: is a broken or looping symbolic link"),
    (["--algo", "sac", "--config", CONFIG], "--algo sac but"),
    (["--algo", "ppo", "--config", CONFIG, "--out", "{file}"], "--out {file}: is a file, not a folder"),
    (["--algo", "ppo", "--config", CONFIG, "--out", "{under}"], "--out {under}: cannot be created: {file} is a file"),
    (["--algo", "ppo", "--config", CONFIG, "--out", ""], "argument --out: '': an empty path"),
    (["--algo", "ppo", "--config", CONFIG, "--out", "a" * 300], "too long a path"),
    (["--algo", "ppo", "--config", CONFIG, "--residual", "--no-residual"],
     "argument --no-residual: not allowed with argument --residual"),
]
SWEEP = [
    ([], "the following arguments are required: --configs"),
    (["--configs"], "argument --configs: expected at least one argument"),
    (["--configs", CONFIG, "--seeds"], "argument --seeds: expected at least one argument"),
    (["--configs", CONFIG, "--seeds", "0", "0"], "seeds = [0, 0]: each seed once"),
    (["--configs", CONFIG, CONFIG], "two configs of one name would share run folders"),
    (["--configs", CONFIG, "--workers", "two"], "argument --workers: 'two': must be a whole number >= 1"),
    (["--configs", CONFIG, "--executor", "dask"], "argument --executor: invalid choice: 'dask'"),
    (["--configs", CONFIG, "--total-steps", "-1"], "argument --total-steps: -1: must be a whole number >= 1"),
    (["--configs", "{absent}"], "agent config not found"),
    (["--configs", CONFIG, "{dir}"], "is a directory; give a YAML file"),
    (["--configs", ""], "argument --configs: '': an empty path"),
    (["--configs", CONFIG, "--out", "{file}"], "--out {file}: is a file, not a folder"),
    (["--configs", CONFIG, "--out", "{under}"], "cannot be created: {file} is a file, not a folder"),
    (["--configs", CONFIG, "--out", ""], "argument --out: '': an empty path"),
    (["--configs", CONFIG, "--out", "{dangling}"], "--out {dangling}: is a broken or looping symbolic link"),
    (["--configs", CONFIG, "--bogus"], "unrecognized arguments: --bogus"),
]
EVALUATE = [  # the rest is tests/test_evaluate_bad_input.py
    (["--out", ""], "argument --out: '': an empty path"),
    (["--agents", ""], "argument --agents: '': an empty path"),
    (["--out"], "argument --out: expected one argument"),
    (["--workers", "1e9"], "argument --workers: invalid int value: '1e9'"),
    (["--executor", "dask"], "argument --executor: invalid choice: 'dask'"),
    (["--env-id", "CartPole-v1"], "argument --env-id: invalid choice: 'CartPole-v1'"),
    (["--bogus"], "unrecognized arguments: --bogus"),
    (["--out", "{under}", "--controllers", "pid", "--agents", "--tasks", "position"],
     "--out {under}: cannot be created: {file} is a file, not a folder"),
]
PAPER = [
    (["--bogus"], "unrecognized arguments: --bogus"),
    (["extra"], "unrecognized arguments: extra"),
    (["--out"], "argument --out: expected one argument"),
    (["--out", ""], "argument --out: '': an empty path"),
    (["--out", "{file}"], "--out {file}: is a file, not a folder"),
    (["--out", "{under}", "--fast"], "--out {under}: cannot be created: {file} is a file, not a folder"),
    (["--fast=1"], "argument --fast: ignored explicit argument '1'"),
]
DEMO = [
    (["--bogus"], "unrecognized arguments: --bogus"),
    (["extra"], "unrecognized arguments: extra"),
    (["--fast=yes"], "argument --fast: ignored explicit argument 'yes'"),
]
ORACLE = [
    ([], "the following arguments are required: --task, --impact"),
    (["--task", "torque", "--impact", "none"], "argument --task: invalid choice: 'torque'"),
    (["--task", "position", "--impact", "hard"], "argument --impact: invalid choice: 'hard'"),
    (["--task", "position", "--impact", "none", "--seed", "x"], "argument --seed: 'x': must be a whole number >= 0"),
    (["--task", "position", "--impact", "none", "--seed", "1", "--seeds", "2"],
     "argument --seeds: not allowed with argument --seed"),
    (["--task", "position", "--impact", "none", "--seeds", "1.5"], "argument --seeds: '1.5': must be a whole number >= 1"),
    (["--task", "position", "--impact", "none", "--max-iter", "0"], "argument --max-iter: 0: must be a whole number >= 1"),
    (["--task", "position", "--impact", "none", "--reward-version", "v9"], "argument --reward-version: invalid choice: 'v9'"),
    (["--task", "position", "--impact", "none", "--warm-start", "nosuch"],
     "--warm-start nosuch: the position task's warm starts are ['lqr', 'vsc_stabilizer', 'oracle_none']"),
    (["--task", "position", "--impact", "none", "--warm-start", ""], "--warm-start : the position task's warm starts"),
    (["--task", "position", "--impact", "none", "--out", "{file}"], "--out {file}: is a file, not a folder"),
    (["--task", "position", "--impact", "none", "--out", "{under}"], "--out {under}: cannot be created: {file} is a file"),
    (["--task", "position", "--impact", "none", "--out", ""], "argument --out: '': an empty path"),
    (["--task", "position", "--impact", "none", "--seeds", "100000000000", "--out", "{file}"],
     "--out {file}: is a file, not a folder"),  # once a list of 10^11 seeds: memory exhausted before any check
]
TUNE = [
    ([], "the following arguments are required: --config"),
    (["--config", CONFIG, "--trials", "1.5"], "argument --trials: '1.5': must be a whole number >= 1"),
    (["--config", CONFIG, "--seed", "-1"], "argument --seed: -1: must be a whole number >= 0"),
    (["--config", "{absent}"], "agent config not found"),
    (["--config", ""], "argument --config: '': an empty path"),
    (["--config", CONFIG, "--out", "{file}"], "--out {file}: is a file, not a folder"),
    (["--config", CONFIG, "--out", "{under}"], "cannot be created: {file} is a file, not a folder"),
    (["--config", CONFIG, "--storage", "bogus"], "--storage 'bogus': not a database URL"),
    (["--config", CONFIG, "--storage", ""], "--storage '': not a database URL"),
    (["--config", CONFIG, "--storage", "nosuch://x"], "--storage 'nosuch://x': unknown database kind 'nosuch'"),
    (["--config", CONFIG, "--storage", "sqlite:///{under}"], "the SQLite file's folder"),
    (["--config", CONFIG, "--storage", "sqlite:///{dir}"], "the SQLite file {dir} is a folder"),
    (["--config", CONFIG, "--storage", "sqlite:///" + "a" * 300], "the SQLite file 'aaaa"),
]
CURVES = [
    ([], "the following arguments are required: runs"),
    (["{absent}"], "no validation/costs.csv in"),
    (["{file}"], "no validation/costs.csv in"),
    ([""], "argument runs: '': not a path"),
    (["a" * 300], "too long a path"),  # was an OSError traceback (File name too long)
    (["ok_seed0", "--out", "{dir}"], "--out {dir}: is a folder; give a file name"),
    (["ok_seed0", "--out", "{under}.png"], "cannot be created: {file} is a file, not a folder"),
    (["ok_seed0", "--out", "{absent}.png"], "its folder"),
    (["ok_seed0", "--out", "curves.txt"], "--out curves.txt: the file type '.txt' is not one of"),
    (["ok_seed0", "--out", "curves"], "--out curves: the file type '(none)' is not one of"),
    (["nocol_seed0"], "no column 'env_steps'"),
    (["text_seed0"], "a row's env_steps or mean_cost is missing or not a number"),
    (["short_seed0"], "a row's env_steps or mean_cost is missing or not a number"),
    (["empty_seed0"], "validation/costs.csv: no validation rows"),
    (["binary_seed0"], "validation/costs.csv: is not UTF-8 text"),
    (["other_seed1", "other_seed2"], "the 2 runs of other share no span of validated env steps"),
    (["ok_seed0", "--bogus"], "unrecognized arguments: --bogus"),
]

TABLE = ([("train", cli.main, ["train"], a, m) for a, m in TRAIN] + [("sweep", cli.main, ["sweep"], a, m) for a, m in SWEEP]
         + [("evaluate", cli.main, ["evaluate"], a, m) for a, m in EVALUATE]
         + [("paper", cli.main, ["paper"], a, m) for a, m in PAPER] + [("demo", cli.main, ["demo"], a, m) for a, m in DEMO]
         + [("oracle", cli.main, ["oracle"], a, m) for a, m in ORACLE]
         + [("paper", _paper, [], a, m) for a, m in PAPER[:4]] + [("demo", _demo, [], a, m) for a, m in DEMO]
         + [("tune", _tune, [], a, m) for a, m in TUNE] + [("curves", _curves, [], a, m) for a, m in CURVES])
PROG = {"train": "sc-gym train", "sweep": "sc-gym sweep", "evaluate": "sc-gym evaluate", "paper": "sc-gym paper",
        "demo": "sc-gym demo", "oracle": "sc-gym oracle", "tune": "python -m agents.tune",
        "curves": "python -m agents.training.curves"}


@pytest.mark.parametrize("name, entry, head, argv, message", TABLE,
                         ids=[f"{n}{'' if h else ' main'} {' '.join(a) or '(none)'}"[:90] for n, _, h, a, _ in TABLE])
def test_a_bad_argument_is_one_line_and_changes_nothing(name, entry, head, argv, message, work, capsys):
    before = snapshot(work)
    code, out, err = _run(entry, head + _expand(argv, work), capsys)
    assert code == 2, (code, out, err)
    assert "Traceback" not in err and err.count("\n") == 1 and out == "", (out, err)
    assert err.startswith(f"{PROG[name]}: error: ") and err.rstrip().endswith(f"(see '{PROG[name]} --help')"), err
    assert _expand([message], work)[0] in err, err
    assert snapshot(work) == before  # nothing written, changed or removed; no new path
    assert not (work / "absent").exists() and not (work / "runs").exists() and not (work / "results").exists()


def test_a_run_folder_that_is_a_file_is_refused_before_training(work, capsys):
    (work / "runs").mkdir()
    (work / "runs" / "ppo_position_residual_seed3").write_text("not a folder\n")
    before = snapshot(work)
    for argv in (["train", "--algo", "ppo", "--config", CONFIG, "--seed", "3"],
                 ["sweep", "--configs", CONFIG, "--seeds", "2", "3"]):
        code, _, err = _run(cli.main, argv, capsys)
        assert code == 2 and err.count("\n") == 1, err
        assert "--out runs: the run folder runs/ppo_position_residual_seed3 is a file, not a folder" in err, err
    assert snapshot(work) == before


def test_an_oracle_cache_file_that_is_a_folder_is_refused_before_solving(work, capsys, monkeypatch):
    import sc_gym.apps.commands.oracle as oracle

    monkeypatch.setattr(oracle, "cache_path", lambda task, impact, seed, out, version:
                        Path(out) / "position_none_nominal_lab_v1_x.json")
    before = snapshot(work)
    code, _, err = _run(cli.main, ["oracle", "--task", "position", "--impact", "none", "--out", "oracle_out"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert "--out oracle_out: oracle_out/position_none_nominal_lab_v1_x.json is a folder" in err, err
    assert snapshot(work) == before


def test_curves_draws_a_good_run(work, capsys, monkeypatch):
    """The checks refuse only what is bad: a good run's curve is drawn (the real plot)."""
    import agents.training.curves as curves

    monkeypatch.undo()  # the real plot
    monkeypatch.chdir(work)
    code, out, err = _run(curves.main, ["ok_seed0", "--out", "c.png"], capsys)
    assert code == 0 and out == "wrote c.png\n" and (work / "c.png").stat().st_size > 1000, err


# ------------------------------------------------------------------------------------------
# the real processes: one per entry module (python -m sc_gym.apps.paper / demo run the same
# main as their in-process rows above), run at once (no traceback reaches a user)
# ------------------------------------------------------------------------------------------
PROCESSES = [
    (["sc_gym.apps.cli", "train", "--algo", "ppo", "--config", CONFIG, "--out", "{file}"],
     "sc-gym train: error: --out {file}: is a file, not a folder"),
    (["agents.train", "--algo", "ppo", "--config", CONFIG, "--out", "{under}"],
     "python -m agents.train: error: --out {under}: cannot be created: {file} is a file, not a folder"),
    (["agents.sweep", "--configs", CONFIG, CONFIG], "python -m agents.sweep: error: config names"),
    (["agents.evaluate", "--out", ""], "sc-gym evaluate: error: argument --out: '': an empty path"),
    (["agents.tune", "--config", CONFIG, "--storage", "bogus"], "python -m agents.tune: error: --storage 'bogus'"),
    (["agents.training.curves", "{absent}"], "python -m agents.training.curves: error: no validation/costs.csv in"),
]


def test_no_traceback_reaches_a_user(tmp_path):
    (tmp_path / "afile").write_text("hi\n")
    (tmp_path / "adir").mkdir()
    before = snapshot(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    procs = [subprocess.Popen([sys.executable, "-m"] + _expand(argv, tmp_path), cwd=tmp_path, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for argv, _ in PROCESSES]
    for p, (argv, message) in zip(procs, PROCESSES):
        out, err = p.communicate(timeout=240)
        assert p.returncode == 2 and "Traceback" not in err, (argv, err)
        assert err.count("\n") == 1 and err.startswith(_expand([message], tmp_path)[0]), (argv, err)
    assert snapshot(tmp_path) == before


# ------------------------------------------------------------------------------------------
# sc-gym oracle end to end on one tiny real case: nominal, no impact, one warm start, one IPOPT
# iteration (seconds): IPOPT stops early, no replay beats the warm start, so the exit code is 1
# and neither a new nor an existing cache file is written
# ------------------------------------------------------------------------------------------
def test_demo_fast_runs_and_writes_nothing(tmp_path, monkeypatch, capsys):
    """The good form of a command the table refuses only bad arguments of (rk4 only: seconds)."""
    monkeypatch.chdir(tmp_path)
    code, out, err = _run(cli.main, ["demo", "--fast"], capsys)
    assert code == 0 and "Traceback" not in err, err
    assert out.count(" rk4 ") == 5 and "reference" not in out and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind", ["fifo", "too big"])
def test_a_config_that_is_no_file_or_too_big_is_not_read(kind, tmp_path, capsys):
    """A FIFO blocked forever and a huge file was read into memory; both are refused before reading."""
    path = tmp_path / "c.yaml"
    if kind == "fifo":
        os.mkfifo(path)
    else:
        with open(path, "wb") as fh:  # sparse: no disk used
            fh.truncate(17 * 1024 ** 2)
    code, _, err = _run(cli.main, ["train", "--algo", "ppo", "--config", str(path), "--out", str(tmp_path / "o")],
                        capsys)
    assert code == 2 and err.count("\n") == 1 and not (tmp_path / "o").exists(), err
    assert ("is not a regular file" if kind == "fifo" else "is 17825792 bytes; a YAML config is at most 16777216") in err


def test_oracle_without_a_solution_writes_nothing(tmp_path, capsys):
    from agents.oracle.cache import cache_path

    old = cache_path("position", "none", None, tmp_path / "out", "v1")  # a previous solution stays as it was
    old.parent.mkdir()
    old.write_text('{"cost": 1.0}')
    code, out, err = _run(cli.main, ["oracle", "--task", "position", "--impact", "none", "--max-iter", "1",
                                     "--warm-start", "lqr", "--out", str(tmp_path / "out")], capsys)
    assert code == 1 and "Traceback" not in err, err
    assert "lqr stage 1: IPOPT failed: return status 'Maximum_Iterations_Exceeded' after 1 iterations" in out, out
    assert out.rstrip().endswith("[oracle] position/none/nominal: no solution whose env replay beats its warm start; "
                                 "nothing written"), out
    assert old.read_text() == '{"cost": 1.0}' and sorted(tmp_path.rglob("*")) == [old.parent, old]
