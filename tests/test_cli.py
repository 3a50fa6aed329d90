"""The ``sc-gym`` command tree (sc_gym.apps.cli): its sub-commands, help, errors and a smoke train."""

import subprocess
import sys

import pytest
import yaml

from agents.agent import load_config
from sc_gym.apps import cli


def test_tree_has_the_six_commands(capsys):
    assert [c.name for c in cli.COMMANDS] == ["train", "sweep", "evaluate", "paper", "demo", "oracle"]
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in ("train", "sweep", "evaluate", "paper", "demo", "oracle"):
        assert f"    {name} " in out


@pytest.mark.parametrize("name, module, option", [("train", "sc_gym.apps.commands.train", "--algo"),
                                                   ("sweep", "sc_gym.apps.commands.sweep", "--executor"),
                                                   ("evaluate", "sc_gym.apps.commands.evaluate", "--seeds"),
                                                   ("paper", "sc_gym.apps.paper", "--out"),
                                                   ("demo", "sc_gym.apps.demo", "--fast"),
                                                   ("oracle", "sc_gym.apps.commands.oracle", "--impact")])
def test_each_command_mounts_its_module(name, module, option, capsys):
    required = {"train": ["--algo", "sac", "--config", "c.yaml"], "sweep": ["--configs", "c.yaml"],
                "oracle": ["--task", "position", "--impact", "none"]}
    args = cli.build_parser().parse_args([name] + required.get(name, []))
    assert args.run is sys.modules[module].run
    with pytest.raises(SystemExit) as exc:
        cli.main([name, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: sc-gym {name} ") and option in out


@pytest.mark.parametrize("argv, message", [
    ([], "sc-gym: error: the following arguments are required: command"),
    (["frob"], "sc-gym: error: argument command: invalid choice: 'frob'"),
    (["train", "--algo", "nope", "--config", "x.yaml"], "sc-gym train: error: argument --algo: invalid choice"),
    (["train", "--algo", "td3", "--config", "configs/agents/sac_position.yaml"],  # a ConfigError of run()
     "sc-gym train: error: --algo td3 but configs/agents/sac_position.yaml configures 'sac'"),
    (["train", "--algo", "sac", "--config", "missing.yaml"], "sc-gym train: error: agent config not found"),
    (["evaluate", "--seeds", "0"], "sc-gym evaluate: error: --seeds 0: must be >= 1"),
    (["paper", "--bogus"], "sc-gym paper: error: unrecognized arguments: --bogus"),
])
def test_a_bad_argument_is_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1, err


def test_train_runs_through_the_tree(tmp_path):
    """``sc-gym train`` on a smoke config (10-step episodes, 40 steps) writes the run folder."""
    cfg = load_config("configs/agents/sac_position.yaml")
    cfg["name"] = "cli_smoke"
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "tau_end": 1.0}
    cfg["total_timesteps"] = 40
    cfg["hyperparameters"] = {**cfg["hyperparameters"], "learning_starts": 20, "batch_size": 16}
    cfg["eval"] = {"freq": 40, "episodes": 1}
    cfg["checkpoint_freq"] = 40
    p = tmp_path / "smoke.yaml"
    p.write_text(yaml.safe_dump(cfg))
    rc = cli.main(["train", "--algo", "sac", "--config", str(p), "--seed", "1", "--out", str(tmp_path), "--no-progress"])
    assert rc == 0
    run = tmp_path / "cli_smoke_seed1"
    assert (run / "model.zip").is_file()
    assert yaml.safe_load((run / "config.yaml").read_text())["total_timesteps"] == 40


def test_a_main_only_module_mounts_as_passthrough(capsys):
    """The slot of a later ``sc-gym oracle``: a module with only main(argv) gets the argv unparsed."""
    tree = cli.COMMANDS + (cli.Command("echo", "sc_gym.apps.commands.train", "pass-through check", passthrough=True),)
    with pytest.raises(SystemExit) as exc:
        cli.main(["echo", "--help"], commands=tree)
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("usage: python -m agents.train")  # train's own main parsed it


def test_lower_layers_do_not_import_the_applications():
    code = ("import sys, sc_gym, agents, agents.training.train, agents.evaluation.evaluate, agents.evaluation.report; "
            "print(sorted(m for m in sys.modules if m.startswith('sc_gym.apps')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
