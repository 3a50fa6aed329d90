"""The layers of docs/architecture.md hold: imports point down only (import-linter's contract in pyproject.toml,
run here), every module has a layer, nothing the controllers import pulls in a higher layer at run
time, no importlib back door, no private name crosses modules, no file over 600 lines, no import cycle."""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sc_gym", "baselines", "agents")
MAX_LINES = 600


def _contract() -> dict:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (layers,) = [c for c in cfg["contracts"] if c["type"] == "layers"]
    return layers


def _layers() -> list:
    """The contract's layers, top first, each a list of module names."""
    return [[m.strip() for m in layer.replace("|", ":").split(":")] for layer in _contract()["layers"]]


def _modules(package: str) -> list:
    out = []
    for f in sorted((ROOT / package).rglob("*.py")):
        parts = f.relative_to(ROOT).with_suffix("").parts
        out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


def _layer_of(module: str, layers: list):
    hits = [i for i, layer in enumerate(layers) for m in layer if module == m or module.startswith(m + ".")]
    return hits


def test_import_contract_is_kept():
    """import-linter over the three packages (static imports, function-level ones included)."""
    exe = Path(sys.executable).parent / "lint-imports"
    r = subprocess.run([str(exe), "--config", str(ROOT / "pyproject.toml")], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "1 kept, 0 broken" in r.stdout


def test_every_module_has_exactly_one_layer():
    layers = _layers()
    for pkg in PACKAGES:
        for mod in _modules(pkg):
            if mod in PACKAGES:  # a top-level package's __init__: checked at run time below
                continue
            hits = _layer_of(mod, layers)
            assert len(hits) == 1, f"module {mod} is in {len(hits)} layers of pyproject's import contract; put it in one"


def _loaded_after(stmt: str) -> set:
    code = f"import sys; {stmt}; print('\\n'.join(sorted(sys.modules)))"
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return set(r.stdout.split())


@pytest.mark.parametrize("stmt, top", [("import sc_gym", 3), ("import baselines", 3), ("import sc_gym.simulation.simulate", 3),
                                       ("import sc_gym.env.single", 2)])
def test_nothing_above_is_loaded_at_run_time(stmt, top):
    """What a layer imports (package __init__ files and importlib included) loads no module of the
    layers above it: ``top`` = index of the lowest layer that may be loaded."""
    layers = _layers()
    loaded = _loaded_after(stmt)
    above = {m for m in loaded if any(i < top for i in _layer_of(m, layers))}
    assert not above, f"`{stmt}` loads {sorted(above)} of a higher layer"
    assert not ({"torch", "stable_baselines3"} & loaded), f"`{stmt}` imports torch/SB3"


def _sources(packages=PACKAGES):
    for pkg in packages:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            yield f, f.read_text()


def test_no_importlib_in_physics_or_controllers():
    layers = _layers()
    lower = {m for layer in layers[3:] for m in layer}
    for f, text in _sources():
        mod = ".".join(f.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        if mod in lower or mod.startswith("baselines"):
            assert "importlib" not in text and "__import__" not in text, f"{f.name} imports dynamically"


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def test_no_private_name_crosses_modules():
    """``from x import _y`` and ``mod._y`` of another module are refused; a package-private module
    (``from . import _kernels``) is fine inside its own package only."""
    bad = []
    for f, text in _sources():
        pkg = f.relative_to(ROOT).parts[0]
        tree = ast.parse(text)
        modules = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                target = node.module or ""
                for a in node.names:
                    modules.add(a.asname or a.name)
                    if _private(a.name) and not (node.level > 0 and not node.module):
                        bad.append(f"{f.name}:{node.lineno} imports {a.name} from {target or '.'}")
                    if node.level == 0 and target.split(".")[0] != pkg and any(_private(p) for p in
                                                                                 (target.split(".") + [a.name])):
                        bad.append(f"{f.name}:{node.lineno} imports the private {target}.{a.name} of another package")
            elif isinstance(node, ast.Import):
                for a in node.names:
                    modules.add(a.asname or a.name.split(".")[0])
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules
                    and _private(node.attr)):
                bad.append(f"{f.name}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert not bad, "\n".join(bad)


def test_no_file_over_600_lines():
    long = {f"{f.relative_to(ROOT)}": n for f, text in _sources() if (n := text.count("\n")) > MAX_LINES}
    assert not long, f"files over {MAX_LINES} lines: {long}"


def _import_graph() -> dict:
    """module -> the project modules it imports (grimp, import-linter's graph: static imports,
    function-level and TYPE_CHECKING ones included)."""
    import grimp

    graph = grimp.build_graph(*PACKAGES, include_external_packages=False)
    return {m: set(graph.find_modules_directly_imported_by(m)) for m in graph.modules}


def _cycles(edges: dict) -> list:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter[0]; counter[0] += 1; stack.append(root); on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter[0]; counter[0] += 1; stack.append(w); on.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop(); on.discard(w); comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_cycle_finder_finds_a_known_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle():
    cycles = _cycles(_import_graph())
    assert not cycles, f"import cycles: {cycles}"
