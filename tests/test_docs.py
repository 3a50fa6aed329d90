"""The documentation site builds strictly, and docs/architecture.md's layer table and code map agree
with the import contract of pyproject.toml ([tool.importlinter]), so neither can drift from it.

A code-map row is one sub-package; its first cell may also name the compatibility modules that sit
in the same layer (e.g. ``sc_gym.vector`` beside ``sc_gym.env``)."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARCHITECTURE = ROOT / "docs" / "architecture.md"


def _contract_layers() -> list:
    """The layers contract's layers, top first, each a list of package/module names."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (layers,) = [c for c in cfg["contracts"] if c["type"] == "layers"]
    return [[m.strip() for m in re.split(r"[:|]", layer) if m.strip()] for layer in layers["layers"]]


def _table(heading: str) -> list:
    """The rows (lists of cell texts) of the first Markdown table under ``## heading``."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    m = re.search(rf"^## {re.escape(heading)}\s*$(.*?)(?=^## |\Z)", text, re.M | re.S)
    assert m, f"docs/architecture.md has no section '## {heading}'"
    lines = [ln.strip() for ln in m.group(1).splitlines() if ln.strip().startswith("|")]
    assert len(lines) > 2, f"no table under '## {heading}' in docs/architecture.md"
    rows = [[c.strip() for c in ln.strip("|").split("|")] for ln in lines]
    return rows[2:]  # header and separator rows


def _names(cell: str) -> list:
    return re.findall(r"`([A-Za-z_][\w.]*)`", cell)


def _exists(name: str) -> bool:
    path = ROOT.joinpath(*name.split("."))
    return (path / "__init__.py").is_file() or path.with_suffix(".py").is_file()


def _layer_number(name: str, layers: list):
    """1 = the lowest layer; None when no layer of the contract holds the name."""
    for i, layer in enumerate(layers):
        if any(name == m or name.startswith(m + ".") for m in layer):
            return len(layers) - i
    return None


def test_mkdocs_build_is_strict_clean(tmp_path):
    if importlib.util.find_spec("mkdocs") is None:
        pytest.skip("mkdocs is not installed (the `docs` extra: pip install -e '.[docs]')")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(ROOT / "mkdocs.yml"),
                        "--site-dir", str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True,
                       timeout=900, env=env)
    assert r.returncode == 0, f"mkdocs build --strict failed:\n{r.stdout[-3000:]}\n{r.stderr[-6000:]}"
    assert (tmp_path / "site" / "index.html").is_file()
    assert (tmp_path / "site" / "architecture" / "index.html").is_file()


def test_layer_table_is_the_contract():
    """The '## Layers' table has one row per layer of the contract, top first, and every package it
    names is in that layer of the contract."""
    layers = _contract_layers()
    rows = _table("Layers")
    numbers = [int(re.match(r"\s*(\d+)", r[0]).group(1)) for r in rows]
    assert numbers == list(range(len(layers), 0, -1)), (
        f"docs/architecture.md's layer table has layers {numbers}; pyproject.toml's contract has {len(layers)}")
    for number, row in zip(numbers, rows):
        names = _names(row[1])
        assert names, f"layer {number} of the layer table names no package"
        for name in names:
            assert _layer_number(name, layers) == number, (
                f"the layer table puts {name} in layer {number}; the contract: {_layer_number(name, layers)}")


def test_code_map_covers_the_contract():
    """Every package and module the contract names appears in the code map; every name in the map
    is an existing package or module that the contract places in the layer its row gives."""
    layers = _contract_layers()
    rows = _table("Code map")
    names = []
    for row in rows:
        found = _names(row[0])
        assert found, f"code-map row {row[0]!r} names no package"
        stated = re.match(r"\s*(\d+)", row[1])
        assert stated, f"code-map row {row[0]!r} gives no layer number"
        for name in found:
            number = _layer_number(name, layers)
            assert number is not None, f"code-map entry {name} is in no layer of pyproject.toml's import contract"
            assert _exists(name), f"code-map entry {name} names no package or module of the repository"
            assert int(stated.group(1)) == number, (
                f"code-map entry {name} says layer {row[1]!r}; the contract puts it in layer {number}")
        names += found
    assert len(names) == len(set(names)), f"the code map names a package twice: {names}"
    missing = [m for layer in layers for m in layer if m not in names]
    assert not missing, f"the contract's {missing} have no entry in docs/architecture.md's code map"
