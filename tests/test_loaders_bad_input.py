"""Bad input at the loaders and at the door (issue 18, classes 2, 5, 10, 11; docs/architecture.md
"Bad input"): YAML files, load_rig / load_scenario, baselines.make's gains, ResidualWrapper's base,
the numbers of train / oracle / sweep / tune, agent folders and load_agent.  Each refusal is one
ConfigError (a ValueError) naming the file or field, the value and what is allowed; a command exits
2 with one line, no traceback, and writes nothing."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import baselines
import sc_gym
from sc_gym.physics.params import ConfigError, load_rig, load_scenario, read_yaml

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "agents" / "pretrained" / "ppo_position_residual_seed0"


# ------------------------------------------------------------------------------------------
# class 10: loaders
# ------------------------------------------------------------------------------------------
@pytest.fixture
def files(tmp_path):
    (tmp_path / "dir.yaml").mkdir()
    (tmp_path / "bin.yaml").write_bytes(b"PK\x03\x04\xa0\xff\xfe\x00")
    (tmp_path / "nul.yaml").write_bytes(b"n_modes: 2\x00\n")
    (tmp_path / "broken.yaml").write_text("n_modes: [1,\n")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    (tmp_path / "dup.yaml").write_text("n_modes: 2\nslider_mass: 0.03\nn_modes: 3\n")
    return tmp_path


@pytest.mark.parametrize("loader", [load_rig, load_scenario], ids=["load_rig", "load_scenario"])
@pytest.mark.parametrize("name, message", [
    ("dir.yaml", "is a directory; give a YAML file"),
    ("bin.yaml", "is not UTF-8 text (byte 0xa0 at offset 4)"),
    ("nul.yaml", "is not valid YAML: character '\\x00' at position 10 is not allowed in YAML"),
    ("broken.yaml", "is not valid YAML: expected the node content, but found '<stream end>' (while parsing a flow "
                    "node) at line 2, column 1"),
    ("list.yaml", "must hold a mapping of fields, got list"),
    ("dup.yaml", "key 'n_modes' is given twice (lines 1 and 3); give each key once"),
    ("missing.yaml", "file not found"),
])
def test_a_bad_file_is_one_line_naming_it(files, loader, name, message):
    with pytest.raises(ConfigError) as exc:
        loader(files / name)
    text = str(exc.value)
    assert message in text and str(files / name) in text and "\n" not in text, text


def test_duplicate_keys_are_refused_at_any_depth_and_merges_still_work(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("a:\n  b: 1\n  b: 2\n")
    with pytest.raises(ConfigError, match=r"key 'b' is given twice \(lines 2 and 3\)"):
        read_yaml(p, "test")
    p.write_text("base: &b {x: 1, y: 2}\nd:\n  <<: *b\n  y: 3\n")  # a merge overridden is not a duplicate
    assert read_yaml(p, "test")["d"] == {"x": 1, "y": 3}


def test_agent_configs_are_read_without_duplicate_keys(tmp_path):
    from agents.agent import load_config

    p = tmp_path / "config.yaml"
    p.write_text((SHIPPED / "config.yaml").read_text() + "seed: 3\n")
    with pytest.raises(ConfigError, match=r"agent config file .*config.yaml: key 'seed' is given twice"):
        load_config(p)


@pytest.mark.parametrize("call, message", [
    (lambda: load_rig(123), "load_rig path = 123: must be a path to a rig YAML file (str or Path) or None"),
    (lambda: load_rig(overrides="n_modes"),
     "load_rig overrides = 'n_modes': must be a mapping of rig fields to values, e.g. {'n_modes': 0}"),
    (lambda: load_rig(overrides=[("n_modes", 1)]), "load_rig overrides = [('n_modes', 1)]: must be a mapping"),
    (lambda: load_rig(overrides={"n_mode": 1}), "rig overrides: unknown field(s) ['n_mode']; allowed fields are"),
    (lambda: load_rig(overrides={"slider_mass": -1}),
     "rig field 'slider_mass' = -1: must be > 0 (kg) (in "),
    (lambda: load_scenario(123), "scenario = 123: must be a shipped scenario's name"),
    (lambda: load_scenario(None), "scenario = None: must be a shipped scenario's name"),
])
def test_loader_arguments(call, message):
    with pytest.raises(ConfigError) as exc:
        call()
    assert str(exc.value).startswith(message), str(exc.value)


def test_unknown_fields_of_a_file_name_the_file(tmp_path):
    p = tmp_path / "rig.yaml"
    p.write_text("n_modes: 2\n1: 2\nbogus: 3\n")  # mixed key types are reported, not a sort TypeError
    with pytest.raises(ConfigError, match=r"rig .*rig.yaml: unknown field\(s\) \['bogus', 1\]"):
        load_rig(p)


# ------------------------------------------------------------------------------------------
# class 5: checked at construction / load
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("controller, task, message", [
    ("nosuch", "position", "field 'controller' = 'nosuch': must be one of the position task's controllers ['vsc',"),
    ("vsc_speed", "position", "field 'controller' = 'vsc_speed': must be one of the position task's controllers"),
    (42, "position", "field 'controller' = 42: must be a controller name or null"),
    ("vsc", "free", "field 'controller' = 'vsc': the free task runs without a controller: must be null"),
])
def test_a_scenarios_controller_is_checked_at_load(tmp_path, controller, task, message):
    p = tmp_path / "s.yaml"
    p.write_text(f"task: {task}\ntheta_star: 1.0\ncontroller: {controller}\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    assert message in str(exc.value) and f"(in {p})" in str(exc.value), str(exc.value)


def test_shipped_scenarios_still_load():
    for name in sc_gym.scenario_names():
        load_scenario(name)


@pytest.fixture(scope="module")
def model():
    return sc_gym.SliderCrankModel(load_rig())


@pytest.mark.parametrize("name, gains, message", [
    ("nosuch", {}, "controller = 'nosuch': unknown; known controllers are position ['vsc',"),
    ("vsc", {"zeta": math.nan}, "controller 'vsc' gain zeta = nan: must be a finite real number"),
    ("vsc", {"zeta": -1.0}, "controller 'vsc' gain zeta = -1.0: must be a finite number > 0"),
    ("vsc", {"k": "abc"}, "controller 'vsc' gain k = 'abc': must be a finite real number"),
    ("vsc", {"k": True}, "controller 'vsc' gain k = True: must be a finite real number"),
    ("vsc", {"kk": 1.0}, "controller 'vsc': unknown gain(s) ['kk']; allowed:"),
    ("vsc_stabilizer", {"mode_pole_real": "abc"}, "gain mode_pole_real = 'abc': must be a finite real number"),
    ("vsc_stabilizer", {"mode_pole_real": 1.0}, "gain mode_pole_real = 1.0: must be < 0"),
    ("vsc_stabilizer", {"tau_switch": [1, 2]}, "gain tau_switch = [1, 2]: must be a finite real number or None"),
    ("vsc_stabilizer", {"tau_switch": True}, "gain tau_switch = True: must be a finite real number or None"),
    ("vsc_shaped", {"shaper_modes": math.inf}, "gain shaper_modes = inf: must be a whole number >= 1"),
    ("vsc_shaped", {"shaper_modes": 0}, "gain shaper_modes = 0: must be a whole number >= 1"),
    ("vsc_shaped", {"shaper_zeta": None}, "gain shaper_zeta = None: must be a finite real number"),
    ("vsc_shaped", {"shaper_zeta": 1.0}, "gain shaper_zeta = 1.0: must be in [0, 1)"),
    ("vsc_shaped", {"shaper_lead": "median"}, "gain shaper_lead = 'median': must be 'mean' or a time in [0, 3.14159] tau"),
    ("vsc_shaped", {"shaper_lead": -0.5}, "gain shaper_lead = -0.5: must be 'mean' or a time in [0, 3.14159] tau"),
    ("vsc_shaped", {"shaper_lead": math.nan}, "gain shaper_lead = nan: must be 'mean' or a time in [0, 3.14159] tau"),
    ("vsc_shaped", {"shaper_lead": 4.0}, "gain shaper_lead = 4.0: must be 'mean' or a time in [0, 3.14159] tau"),
    ("vsc_shaped", {"shaper_lead": True}, "gain shaper_lead = True: must be 'mean' or a time in [0, 3.14159] tau"),
    ("vsc_shaped", {"shaper_lead": None}, "gain shaper_lead = None: must be 'mean' or a time in [0, 3.14159] tau"),
    ("pid", {"kp": True}, "controller 'pid' gain kp = True: must be a finite real number or None"),
    ("lqr", {"schedule": "abc"}, "controller 'lqr' gain schedule = 'abc': must be True or False"),
])
def test_baselines_make_refuses_a_bad_name_or_gain(model, name, gains, message):
    with pytest.raises(ConfigError) as exc:
        baselines.make(name, model, **gains)
    assert message in str(exc.value) and f"'{name}'" in str(exc.value), str(exc.value)


def test_baselines_make_takes_good_gains(model):
    c = baselines.make("vsc_stabilizer", model, zeta=np.float64(0.8), tau_switch=None, mode_pole_real=-2)
    assert c.tau_switch == load_scenario("lab").tau_switch
    assert baselines.make("pid", model, kp=0.0, ki=None).kp == 0.0


@pytest.fixture(scope="module")
def position_env():
    import gymnasium as gym

    env = gym.make(sc_gym.ENV_ID_V1, task="position", impact="none")
    yield env
    env.close()


@pytest.mark.parametrize("base, message", [
    (42, "ResidualWrapper base = 42: must be one of ['default', 'vsc', 'vsc_stabilizer', "),
    (None, "ResidualWrapper base = None: must be one of ['default',"),
    ("nosuch", "ResidualWrapper base = 'nosuch': must be one of ['default', 'vsc',"),
    ("vsc_speed", "ResidualWrapper base = 'vsc_speed': must be one of ['default', 'vsc',"),
])
def test_residual_wrapper_checks_its_base_at_construction(position_env, base, message):
    from sc_gym.env.wrappers import ResidualWrapper

    with pytest.raises(ConfigError) as exc:
        ResidualWrapper(position_env, base=base)
    assert str(exc.value).startswith(message), str(exc.value)


# ------------------------------------------------------------------------------------------
# commands: one line, exit 2, nothing written (classes 2 and 5)
# ------------------------------------------------------------------------------------------
CONFIG = str(ROOT / "configs" / "agents" / "ppo_position.yaml")


def _command(module: str, argv: list, capsys) -> str:
    mod = __import__(module, fromlist=["main"])
    with pytest.raises(SystemExit) as exc:
        mod.main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    assert "Traceback" not in err and err.count("\n") == 1, err
    return err


@pytest.mark.parametrize("module, argv, message", [
    ("sc_gym.apps.commands.oracle", ["--task", "position", "--impact", "none", "--max-iter", "-1"],
     "sc-gym oracle: error: argument --max-iter: -1: must be a whole number >= 1"),
    ("sc_gym.apps.commands.oracle", ["--task", "position", "--impact", "none", "--seeds", "-3"],
     "sc-gym oracle: error: argument --seeds: -3: must be a whole number >= 1"),
    ("sc_gym.apps.commands.oracle", ["--task", "position", "--impact", "none", "--seeds", "0"],
     "sc-gym oracle: error: argument --seeds: 0: must be a whole number >= 1"),
    ("sc_gym.apps.commands.oracle", ["--task", "position", "--impact", "none", "--seed", "-1"],
     "sc-gym oracle: error: argument --seed: -1: must be a whole number >= 0"),
    ("sc_gym.apps.commands.oracle", ["--task", "speed", "--impact", "none", "--warm-start", "lqr"],
     "sc-gym oracle: error: --warm-start lqr: the speed task's warm starts are ['vsc_speed', 'pid_speed', 'oracle_none']"),
    ("sc_gym.apps.commands.train", ["--algo", "ppo", "--config", CONFIG, "--total-steps", "-5"],
     "python -m agents.train: error: argument --total-steps: -5: must be a whole number >= 1"),
    ("sc_gym.apps.commands.train", ["--algo", "ppo", "--config", CONFIG, "--seed", "-1"],
     "python -m agents.train: error: argument --seed: -1: must be a whole number >= 0"),
    ("sc_gym.apps.commands.train", ["--algo", "ppo", "--config", CONFIG, "--seed", "20000"],
     "python -m agents.train: error: seed = 20000 with n_envs = 32: training env seeds"),
    ("sc_gym.apps.commands.sweep", ["--configs", CONFIG, "--seeds", "0", "-1"],
     "python -m agents.sweep: error: argument --seeds: -1: must be a whole number >= 0"),
    ("sc_gym.apps.commands.sweep", ["--configs", CONFIG, "--workers", "0"],
     "python -m agents.sweep: error: argument --workers: 0: must be a whole number >= 1"),
    ("sc_gym.apps.commands.sweep", ["--configs", CONFIG, "--seeds", "0", "20000"],
     "python -m agents.sweep: error: seed = 20000 with n_envs = 32"),
    ("sc_gym.apps.commands.tune", ["--config", CONFIG, "--trials", "0"],
     "python -m agents.tune: error: argument --trials: 0: must be a whole number >= 1"),
    ("sc_gym.apps.commands.tune", ["--config", CONFIG, "--steps", "x"],
     "python -m agents.tune: error: argument --steps: 'x': must be a whole number >= 1"),
])
def test_a_bad_number_is_refused_before_any_work(module, argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    err = _command(module, argv + ["--out", str(out)], capsys)
    assert err.startswith(message), err
    assert not out.exists()


@pytest.mark.parametrize("make, message", [
    (lambda d: d, "is a directory; give a YAML file"),
    (lambda d: shutil.copyfile(SHIPPED / "model.zip", d / "model.yaml") and d / "model.yaml", "is not UTF-8 text"),
    (lambda d: (d / "c.yaml").write_text("name: [x\n") and d / "c.yaml", "is not valid YAML"),
    (lambda d: (d / "c.yaml").write_text(Path(CONFIG).read_text().replace("n_epochs", "n_epochz")) and d / "c.yaml",
     "hyperparameter(s) ['n_epochz'] are not PPO's"),
])
def test_train_config_that_cannot_be_read(tmp_path, capsys, make, message):
    src = tmp_path / "src"
    src.mkdir()
    config = make(src)
    out = tmp_path / "out"
    err = _command("sc_gym.apps.commands.train", ["--algo", "ppo", "--config", str(config), "--out", str(out),
                                                  "--total-steps", "10"], capsys)
    assert message in err, err
    assert not out.exists()


def test_a_command_process_prints_no_traceback(tmp_path):
    """The real process: ``sc-gym train --config <a directory>`` exits 2 with one line."""
    r = subprocess.run([sys.executable, "-m", "sc_gym.apps.cli", "train", "--algo", "ppo", "--config", str(tmp_path),
                        "--out", str(tmp_path / "out")], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.strip() == (f"sc-gym train: error: agent config file {tmp_path} is a directory; give a YAML file "
                                "(see 'sc-gym train --help')")
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------------------
# classes 2 and 11: agent folders, checked at load
# ------------------------------------------------------------------------------------------
def _rezip(src: Path, dst: Path, change) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = change(item.filename, zin.read(item))
            if data is not None:
                zout.writestr(item, data)


def _cfg_text(replace):
    return lambda d: (d / "config.yaml").write_text(replace((SHIPPED / "config.yaml").read_text()))


ZIP = SHIPPED / "model.zip"
DAMAGES = {
    "broken config.yaml": (_cfg_text(lambda t: "name: [x\n"), "config.yaml is not valid YAML: expected ','"),
    "config.yaml a directory": (lambda d: ((d / "config.yaml").unlink(), (d / "config.yaml").mkdir()),
                                "must hold model.zip and config.yaml"),
    "missing field": (_cfg_text(lambda t: t.replace("env_kwargs:", "env_kwargz:")),
                      "config.yaml: missing field 'env_kwargs'"),
    "truncated model.zip": (lambda d: (d / "model.zip").write_bytes(ZIP.read_bytes()[: ZIP.stat().st_size // 2]),
                            "model.zip: missing member(s) ['data', 'policy.pth'] (truncated or incomplete?)"),
    "model.zip cut to 100 bytes": (lambda d: (d / "model.zip").write_bytes(ZIP.read_bytes()[:100]),
                                   "model.zip: not a zip archive"),
    "model.zip bytes zeroed": (lambda d: (d / "model.zip").write_bytes(
        ZIP.read_bytes()[:50000] + b"\0" * 100 + ZIP.read_bytes()[50100:]),
        "model.zip: member 'policy.pth' is damaged (bad CRC)"),
    "model.zip without policy.pth": (lambda d: _rezip(ZIP, d / "model.zip",
                                                      lambda n, b: None if n == "policy.pth" else b),
                                     "model.zip: missing member(s) ['policy.pth']"),
    "model.zip bad data": (lambda d: _rezip(ZIP, d / "model.zip", lambda n, b: b"{x" if n == "data" else b),
                           "model.zip: its 'data' member is not valid JSON"),
    "model.zip bad policy.pth": (lambda d: _rezip(ZIP, d / "model.zip",
                                                  lambda n, b: b"garbage" if n == "policy.pth" else b),
                                 "model.zip: a parameter file (.pth) cannot be unpickled (corrupt?)"),
    "sac config over a ppo model": (_cfg_text(lambda t: t.replace("algo: ppo", "algo: sac")),
                                    "model.zip holds a ppo model (ActorCriticPolicy) but config.yaml says algo = 'sac'"),
    "config of the other task": (_cfg_text(lambda t: t.replace("position", "speed").replace("vsc_stabilizer",
                                                                                              "vsc_speed")),
                                 "model.zip's policy takes observations of shape (17,), but the env of config.yaml "
                                 "(SliderCrankImpact-v1, task = 'speed'"),
    "observations of another rig": (_cfg_text(lambda t: t.replace("randomize: true", "randomize: true\n  rig: {n_modes: 3}")),
                                    "gives (19,): the config is not the model's"),
    "obs_normalizer.npz garbage": (lambda d: (d / "obs_normalizer.npz").write_bytes(b"garbage"),
                                   "obs_normalizer.npz: not an .npz archive (truncated or corrupt)"),
    "obs_normalizer.npz missing arrays": (lambda d: np.savez(d / "obs_normalizer.npz", mean=np.zeros(17)),
                                          "obs_normalizer.npz: missing array(s) ['var', 'clip', 'eps']"),
    "obs_normalizer.npz of another shape": (
        lambda d: np.savez(d / "obs_normalizer.npz", mean=np.zeros(3), var=np.ones(3), clip=10.0, eps=1e-8),
        "obs_normalizer.npz: statistics of shape (3,), but the agent's observations have shape (17,)"),
    "obs_normalizer.npz negative var": (
        lambda d: np.savez(d / "obs_normalizer.npz", mean=np.zeros(17), var=-np.ones(17), clip=10.0, eps=1e-8),
        "obs_normalizer.npz: mean and var must be finite and var >= 0"),
    "obs_normalizer.npz missing": (lambda d: (d / "obs_normalizer.npz").unlink(),
                                   "normalize_obs: true but obs_normalizer.npz is missing"),
}


@pytest.fixture(scope="module")
def damaged(tmp_path_factory):
    root = tmp_path_factory.mktemp("agents")
    out = {}
    for i, (name, (damage, message)) in enumerate(DAMAGES.items()):
        d = root / f"agent{i}"
        shutil.copytree(SHIPPED, d)
        damage(d)
        out[name] = (d, message)
    return out


@pytest.mark.parametrize("name", list(DAMAGES))
def test_load_agent_refuses_what_it_cannot_run(damaged, name):
    from agents.agent import load_agent

    folder, message = damaged[name]
    with pytest.raises(ConfigError) as exc:
        load_agent(folder)
    text = str(exc.value)
    assert message in text and str(folder) in text and "\n" not in text, text


def test_the_shipped_agent_still_loads_and_acts():
    from agents.agent import load_agent

    agent = load_agent(SHIPPED)
    env = agent.make_env(impact="none")
    obs, _ = env.reset(seed=0)
    assert agent.predict(obs).shape == env.action_space.shape
    env.close()


@pytest.mark.parametrize("name", ["broken config.yaml", "missing field", "truncated model.zip",
                                  "sac config over a ppo model", "obs_normalizer.npz of another shape"])
def test_evaluate_refuses_a_broken_agent_folder_in_one_line(damaged, name, tmp_path, capsys):
    folder, message = damaged[name]
    out = tmp_path / "eval"
    err = _command("sc_gym.apps.commands.evaluate", ["--tasks", "position", "--impacts", "none", "--seeds", "1",
                                                     "--controllers", "vsc", "--agents", str(folder), "--out", str(out),
                                                     "--workers", "1", "--no-progress"], capsys)
    assert message in err, err
    assert not out.exists()
