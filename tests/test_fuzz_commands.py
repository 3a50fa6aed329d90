"""Property-based fuzz over the commands' arguments (issue 18; docs/architecture.md, "Bad input").

The argument vectors are built from each command's real options, read from its argparse tree
(``sc_gym.apps.cli.build_parser()``, and the parsers of ``python -m agents.tune`` and
``python -m agents.training.curves``), with random values: numbers (negative, huge, nan, not
whole), text, empty strings, and paths to a file, a folder, an absent path, a path under a file, the
shipped configs and an agent folder.  The commands' work is replaced by recorders that check the
arguments they are handed and stop there (nothing heavy runs).  The property: every argv either
reaches the work with valid arguments, or exits 2 with one line ``<prog>: error: ...`` on stderr,
no traceback and nothing written; never another exception.  Derandomized, so a run is the same
each time."""

import contextlib
import io
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from argv_work import expand, make_paths, snapshot
from sc_gym.apps import cli
from sc_gym.apps.commands.parser import OneLineErrorParser, check_out_folder

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = [str(ROOT / "configs" / "agents" / n) for n in ("ppo_position.yaml", "sac_speed.yaml", "td3_position.yaml")]
AGENT = str(ROOT / "agents" / "pretrained" / "ppo_position_lqr_residual_seed0")


class Reached(Exception):
    """The (patched) work was reached with arguments its recorder checked."""


# ------------------------------------------------------------------------------------------
# the working folder and the recorders of the commands' work
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def work(tmp_path_factory):
    w = tmp_path_factory.mktemp("fuzz")
    make_paths(w)
    (w / "run_seed0" / "validation").mkdir(parents=True)
    (w / "run_seed0" / "validation" / "costs.csv").write_text("env_steps,mean_cost\n0,2.0\n100,1.0\n")
    (w / "bad_seed0" / "validation").mkdir(parents=True)
    (w / "bad_seed0" / "validation" / "costs.csv").write_text("env_steps,mean_cost\n0,x\n")
    return w


def _record_train(cfg, seed, out, progress=True):
    from agents.agent import ALGOS
    from agents.training.train import check_seed

    assert isinstance(cfg, dict) and cfg["algo"] in ALGOS
    check_seed(seed, cfg)  # a ConfigError here would be a seed the command let through
    check_out_folder("--out", out)
    assert not (Path(out) / f"{cfg['name']}_seed{seed}").is_file()
    raise Reached("train")


def _record_run_jobs(fn, jobs, finished, workers, executor):
    from agents.evaluation.executor import EXECUTORS

    assert isinstance(workers, int) and workers >= 1 and executor in EXECUTORS
    keys = [(j.cfg["name"], j.seed) for j in jobs]
    assert len(set(keys)) == len(keys)
    for j in jobs:
        check_out_folder("--out", j.out)
    raise Reached("sweep")


def _record_solve_cell(task, impact, seed=None, *, max_iter, cache_dir, log, version, warm_starts):
    from agents.oracle.cache import CACHE_DIR, ENV_IDS, WARM_STARTS

    assert task in WARM_STARTS and impact in ("none", "gmb", "cfm", "cfm_emc") and version in ENV_IDS
    assert seed is None or (isinstance(seed, int) and seed >= 0)
    assert isinstance(max_iter, int) and max_iter >= 1
    assert warm_starts is None or set(warm_starts) <= set(WARM_STARTS[task]) | {"oracle_none"}
    check_out_folder("--out", cache_dir or CACHE_DIR)
    raise Reached("oracle")


def _record_reproduce(out, fast=False):
    assert str(out) and isinstance(fast, bool)
    check_out_folder("--out", out)
    raise Reached("paper")


def _record_demo(fast=False):
    assert isinstance(fast, bool)
    raise Reached("demo")


def _record_evaluate(out):
    check_out_folder("--out", out)
    raise Reached("evaluate")


def _record_study(study_name, storage, **kwargs):
    from sc_gym.apps.commands.tune import check_storage

    check_storage(storage)
    raise Reached("tune")


def _record_curves(runs, path):
    from agents.training.curves import check_image_path, read_curves

    check_image_path(Path(path))
    assert read_curves(runs)
    raise Reached("curves")


@pytest.fixture(scope="module")
def patched():
    """The commands' work replaced by the recorders; agent folders checked once each (cached)."""
    import optuna

    import agents.training.curves as curves
    import agents.training.sweep as lib_sweep
    import sc_gym.apps.commands.evaluate as evaluate
    import sc_gym.apps.commands.oracle as oracle
    import sc_gym.apps.commands.train as train
    import sc_gym.apps.demo as demo
    import sc_gym.apps.paper as paper

    checked = {}

    def check_agent_once(path, _real=evaluate.check_agent):
        key = str(path)
        if key not in checked:
            try:
                checked[key] = (_real(path), None)
            except Exception as exc:  # noqa: BLE001  replayed as it was raised (a ConfigError)
                checked[key] = (None, exc)
        value, exc = checked[key]
        if exc is not None:
            raise exc
        return value

    mp = pytest.MonkeyPatch()
    for module, name, fn in ((train, "train", _record_train), (lib_sweep, "run_jobs", _record_run_jobs),
                             (oracle, "solve_cell", _record_solve_cell), (paper, "reproduce", _record_reproduce),
                             (demo, "print_demo", _record_demo), (evaluate, "_make_folder", _record_evaluate),
                             (evaluate, "check_agent", check_agent_once), (optuna, "create_study", _record_study),
                             (curves, "plot_learning_curves", _record_curves),
                             (oracle, "oracle_cost", lambda *a, **k: None)):  # --resume: nothing cached, every cell solved
        mp.setattr(module, name, fn)
    yield
    mp.undo()


# ------------------------------------------------------------------------------------------
# the commands and their options, from the argparse trees
# ------------------------------------------------------------------------------------------
def _own_parser(prog, add_arguments):
    p = OneLineErrorParser(prog=prog)
    add_arguments(p)
    return p


def _commands():
    """name -> (the parser whose options are fuzzed, the entry to call with argv, its argv head, prog)."""
    import agents.training.curves as curves
    import sc_gym.apps.commands.tune as tune

    tree = cli.build_parser()
    sub = next(a for a in tree._actions if a.dest == "command_name")
    out = {name: (p, cli.main, [name], f"sc-gym {name}") for name, p in sub.choices.items()}
    out["tune"] = (_own_parser("python -m agents.tune", tune.add_arguments), tune.main, [], "python -m agents.tune")
    out["curves"] = (_own_parser("python -m agents.training.curves", curves._add_arguments), curves.main, [],
                     "python -m agents.training.curves")
    return out


COMMANDS = _commands()


def test_the_fuzz_sees_every_command():
    assert set(COMMANDS) == {"train", "sweep", "evaluate", "paper", "demo", "oracle", "tune", "curves"}
    for name, (parser, *_rest) in COMMANDS.items():
        assert [a for a in parser._actions if a.option_strings and "-h" not in a.option_strings or not a.option_strings]


NUMBERS = ["-1", "0", "1", "2", "3", "7", "-3", "1.5", "1e3", "nan", "inf", "-inf", "99999999999999999999",
           "1000000000", "0x10", " 2", "-0", "+4"]
TEXTS = ["", " ", "abc", "--", "-x", "none", "position", "speed", "v0", "v1", "lqr", "pid", "é", "a" * 300]
PATHS = ["{file}", "{dir}", "{absent}", "{under}", "{loop}", "/dev/zero", "{file}.png", "out.png", "curves.txt", "run_seed0", "bad_seed0",
         *CONFIGS, AGENT, "sqlite:///x.db", "sqlite:///{under}/x.db", "bogus://x"]


#: values an option of this dest would take in a real run (so the fuzz reaches the work as well)
GOOD = {"config": CONFIGS, "configs": CONFIGS, "seed": ["0", "1", "2"], "seeds": ["0", "1", "2", "3"],
        "out": ["{dir}", "newout", "{absent}"], "total_steps": ["1", "100"], "steps": ["1", "100"],
        "trials": ["1", "3"], "max_iter": ["1", "20"], "workers": ["1", "2"], "agents": [AGENT],
        "runs": ["run_seed0"], "storage": ["sqlite:///x.db", "sqlite:///:memory:"], "controllers": ["pid", "lqr", "vsc"],
        "warm_start": ["lqr", "vsc_stabilizer", "oracle_none", "pid_speed"]}


def _values(action, mode):
    """A value of ``action``: in mode "good" one of a real run (where known), "mixed" mostly so, "wild" anything."""
    bad = [st.sampled_from(NUMBERS), st.sampled_from(TEXTS), st.sampled_from(PATHS),
           st.integers(-10 ** 30, 10 ** 30).map(str)]
    good = sorted(action.choices) if action.choices else GOOD.get(action.dest)
    if not good:
        return st.one_of(*bad)
    if mode == "good":
        return st.sampled_from(good)
    return st.one_of(*([st.sampled_from(good)] * (4 if mode == "mixed" else 1)), *bad)


def _count(action, mode):
    """How many values an option takes (outside mode "good" sometimes one too few or too many)."""
    if action.nargs == 0:
        return st.just(0) if mode == "good" else st.sampled_from([0, 0, 0, 1])
    if action.nargs in ("+", "*"):
        return st.integers(1, 2) if mode == "good" else st.integers(0, 3)
    if action.nargs == "?":
        return st.integers(0, 1)
    return st.just(1) if mode == "good" else st.sampled_from([1, 1, 1, 1, 0, 2])


@st.composite
def argvs(draw, name):
    parser = COMMANDS[name][0]
    mode = draw(st.sampled_from(["good", "mixed", "wild"]))
    actions = [a for a in parser._actions if a.dest not in ("help",)]
    required = [a for a in actions if a.required]
    optional = [a for a in actions if not a.required]
    chosen = (required if draw(st.integers(0, 9)) else []) + draw(st.lists(st.sampled_from(optional), max_size=4)
                                                                  if optional else st.just([]))
    argv = []
    for a in draw(st.permutations(chosen)):
        if a.option_strings:
            argv.append(draw(st.sampled_from(a.option_strings)))
        argv += [draw(_values(a, mode)) for _ in range(draw(_count(a, mode)))]
    if draw(st.integers(0, 11)) == 0:
        argv.insert(draw(st.integers(0, len(argv))), draw(st.sampled_from(["--bogus", "extra", "-q", "--out="])))
    return argv


# ------------------------------------------------------------------------------------------
# the property
# ------------------------------------------------------------------------------------------

def _restore(folder: Path, before: dict) -> None:
    """Remove what an accepted argv made (e.g. tune's --out folder), so each example starts alike."""
    for p in sorted(folder.rglob("*"), reverse=True):
        if str(p.relative_to(folder)) not in before:
            shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()



def check_argv(name, argv, work):
    parser, entry, head, prog = COMMANDS[name]
    argv = expand(argv, work)
    before = snapshot(work)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = entry(head + argv)
            outcome = f"returned {code}"
        except Reached:
            outcome = "reached"
        except SystemExit as exc:
            outcome = exc.code
    err = err.getvalue()
    if outcome == "reached":
        _restore(work, before)
        return "reached"
    assert outcome == 2, (argv, outcome, err)  # neither returned without its work nor another exit code
    assert "Traceback" not in err and err.count("\n") == 1, (argv, err)
    assert err.startswith(f"{prog}: error: ") and err.endswith(f"(see '{prog} --help')\n"), (argv, err)
    assert snapshot(work) == before, argv  # a rejected argv writes nothing
    return "refused"


#: examples per command (evaluate checks its agent folders and suite: slower an example)
EXAMPLES = {"evaluate": 40}


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_argv_reaches_the_work_or_is_one_line(name, work, patched, monkeypatch):
    monkeypatch.chdir(work)  # the default --out paths land in the working folder
    seen = []

    @settings(derandomize=True, deadline=None, max_examples=EXAMPLES.get(name, 80), database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
    @given(argvs(name))
    def prop(argv):
        seen.append(check_argv(name, argv, work))

    prop()
    assert "refused" in seen  # the fuzz reaches both sides
    if name != "curves":  # curves' runs come from a small pool
        assert "reached" in seen, name
