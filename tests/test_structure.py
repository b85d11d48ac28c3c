"""The code's shape: the core in layers, no import cycle in core/ or plugins/, no plugin importing another, the
core naming none, and docs/architecture.md's picture of the layers true to the tree."""

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ROOTS = [ROOT / "core", ROOT / "kit"] + sorted(p for p in (ROOT / "plugins").iterdir() if p.is_dir())
LIBRARIES = ("demonet", "demonet_kit")  # what a plugin may import: the core, and the simulation kit (kit/)


def modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for root in ROOTS:
        for f in root.rglob("*.py"):
            rel = f.relative_to(root).with_suffix("")
            if not rel.parts[0].startswith("demonet") or "tests" in rel.parts:
                continue
            parts = list(rel.parts)
            is_pkg = parts[-1] == "__init__"
            out[".".join(parts[:-1] if is_pkg else parts)] = (f, is_pkg)
    return out


def imported(mod: str, f: Path, is_pkg: bool) -> list[tuple[str, list[str]]]:
    """Every import statement of a module, as (the absolute module it imports from, the names it takes)."""
    here = mod.split(".") if is_pkg else mod.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(f.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                pkg = ".".join(here[:len(here) - (node.level - 1)] + ([node.module] if node.module else []))
            else:
                pkg = node.module or ""
            out.append((pkg, [a.name for a in node.names]))
    return out


def imports(mods: dict[str, tuple[Path, bool]]) -> dict[str, set[str]]:
    """module -> the demonet modules it imports anywhere in it (lazy imports in functions included), not
    counting its own ancestor packages (Python runs those first whatever the module does)."""
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for mod, (f, is_pkg) in mods.items():
        for pkg, names in imported(mod, f, is_pkg):
            targets = [f"{pkg}.{n}" if f"{pkg}.{n}" in mods else pkg for n in names] or [pkg]
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != mod and not mod.startswith(t + "."):
                    edges[mod].add(t)
    return edges


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in edges:
        if v not in index:
            visit(v)
    return out


def test_there_is_no_import_cycle_in_core_or_plugins():
    mods = modules()
    assert "demonet.cli" in mods and "demonet_vision_som.backend" in mods
    assert cycles(imports(mods)) == []


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_plugin_imports_another_and_the_core_imports_none():
    mods = modules()
    edges = imports(mods)
    for mod, targets in edges.items():
        top = mod.split(".")[0]
        allowed = ("demonet",) if top == "demonet" else (top, *LIBRARIES) if top not in LIBRARIES else LIBRARIES
        bad = [t for t in targets if t.split(".")[0] not in allowed]
        assert not bad, f"{mod} imports {bad}"


def test_the_core_holds_no_simulation_kit():
    """The kit (scenarios, conditions, the drawn renderer, the paper's cases, the demo...) is its own
    distribution: the core imports none of it, anywhere, lazily neither, and ships no scenario file."""
    edges = imports(modules())
    bad = sorted(f"{m} imports {t}" for m, targets in edges.items() if m.split(".")[0] == "demonet"
                 for t in targets if t.split(".")[0] == "demonet_kit")
    assert not bad, bad
    assert not list((ROOT / "core").rglob("*.yaml"))
    assert "demonet_kit" in {m.split(".")[0] for m in modules()} and "demonet_kit.hooks" in modules()


def test_building_the_plugin_table_imports_neither_the_cli_nor_argparse():
    import subprocess

    code = ("import sys, demonet.plugins as p; p.manager().table(); "
            "print('argparse' in sys.modules, any(m.startswith(('demonet.cli', 'demonet.commands')) for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["False", "False"], out.stderr


def test_the_core_names_no_plugin_outside_its_table_of_defaults():
    """Which implementation a stage gets by default is configured in one place (demonet.plugins.DEFAULTS);
    no other core module names a plugin's implementation in its code."""
    from demonet.plugins import manager

    pm = manager()
    names = {n for stage in ("vision", "motion", "planner", "robot") for n in pm.names(stage)
             if pm.get(stage, n).distribution != "demonet"}
    assert {"som", "dmcontrol", "astar"} <= names
    for f in sorted((ROOT / "core" / "demonet").rglob("*.py")):
        if f.name in ("plugins.py", "scaffold.py"):  # the defaults table; the template's example text
            continue
        tree = ast.parse(f.read_text())
        docs = {id(n.body[0].value) for n in ast.walk(tree)
                if isinstance(n, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))
                and n.body and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
        named = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
                 and id(n) not in docs and n.value in names]
        assert not named, f"{f.relative_to(ROOT)} names {named}"


# The core's layers, lowest first: a module of one imports its own layer and the layers below it, never one above.
# docs/architecture.md opens with their picture (checked below); demonet/_moved.py keeps the old flat paths working.
LAYERS = ("contract", "domain", "perception", "runtime", "usecases", "tools", "cli")
OUTSIDE = {"demonet", "demonet.__main__", "demonet._moved"}  # the package's face, `python -m demonet`, the old paths
CORE = ROOT / "core" / "demonet"


def core_modules() -> dict[str, tuple[Path, bool]]:
    return {m: v for m, v in modules().items() if v[0].is_relative_to(CORE)}


def layer(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def test_every_core_module_is_in_a_layer():
    assert {f.name for f in CORE.iterdir() if f.is_dir() and (f / "__init__.py").exists()} == set(LAYERS)
    stray = sorted(m for m in core_modules() if m not in OUTSIDE and layer(m) is None)
    assert not stray, f"modules in no layer: {stray}"


def test_no_layer_imports_a_layer_above_it():
    edges = imports(core_modules())
    bad = [f"{m} ({layer(m)}) imports {t} ({layer(t)})" for m, targets in sorted(edges.items()) if m not in OUTSIDE
           for t in sorted(targets) if layer(t) and LAYERS.index(layer(t)) > LAYERS.index(layer(m))]
    assert not bad, "\n".join(bad)


def test_the_layer_check_catches_an_import_upwards(tmp_path, monkeypatch):
    pkg = tmp_path / "demonet"
    for d, body in (("domain", "from demonet.usecases import flow\n"), ("usecases", "")):
        (pkg / d).mkdir(parents=True)
        (pkg / d / "__init__.py").write_text("")
        (pkg / d / "flow.py").write_text(body)
    (pkg / "__init__.py").write_text("")
    monkeypatch.setattr(sys.modules[__name__], "ROOTS", [tmp_path])
    edges = imports(modules())
    assert edges["demonet.domain.flow"] == {"demonet.usecases.flow"}
    assert LAYERS.index("usecases") > LAYERS.index("domain")


def test_the_core_imports_its_modules_by_their_paths_now():
    """An old flat path would hide an import from the layer check; the core uses none of them."""
    from demonet._moved import new_name

    old = [f"{mod}: {n}" for mod, (f, is_pkg) in core_modules().items() for pkg, names in imported(mod, f, is_pkg)
           for n in [pkg] + [f"{pkg}.{a}" for a in names] if new_name(n) is not None]
    assert not old, old


def test_every_old_path_imports_the_module_at_its_new_path():
    """In a fresh interpreter, as a plugin or a user would: the same module object, submodules too, and
    ``from demonet import bus`` without importing it first."""
    from demonet._moved import MOVED

    code = ("import importlib, sys, demonet\n"
            "from demonet._moved import MOVED\n"
            "for old, new in MOVED.items():\n"
            "    assert importlib.import_module(old) is importlib.import_module(new), old\n"
            "import demonet.vision.tracker, demonet.perception.vision.tracker as t\n"
            "assert demonet.vision.tracker is t\n"
            "from demonet.stage import RobotRunner\n"
            "from demonet.runtime.runners.robot import RobotRunner as R\n"
            "assert RobotRunner is R\n"
            "assert demonet.messages is importlib.import_module('demonet.contract.messages')\n"
            "print(len(MOVED))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [str(len(MOVED))]
    assert all(not old.split(".", 1)[1].split(".")[0] in LAYERS for old in MOVED)


def picture() -> list[str]:
    """The opening picture of docs/architecture.md: the lines of its first code block."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    head = text.split("\n## ", 1)[0]
    assert head.count("```") >= 2, "docs/architecture.md opens with the picture of the layers"
    return head.split("```", 2)[1].splitlines()[1:]


def test_the_architecture_picture_names_every_layer_and_every_module_in_it():
    """Each layer's band lists the modules of its folder (names of files and subpackages, a subpackage's
    modules in braces), all of them and nothing else, and the bands stand top (cli) to bottom (contract)."""
    lines = picture()
    header = next(i for i, line in enumerate(lines) if "its modules" in line)
    start, end = lines[header].index("its modules"), lines[header].index("a demonstration's")
    bands: dict[str, list[str]] = {}
    current = None
    for line in lines[header + 2:]:
        label = line[:start].strip()
        if label:
            assert label.endswith("/") and label[:-1] in LAYERS, f"not a layer: {label!r}"
            current = label[:-1]
            bands[current] = []
        assert current, line
        bands[current].append(line[start:end])
    assert list(bands) == list(reversed(LAYERS)), "the picture's bands, top to bottom, are the layers, highest first"
    mods = core_modules()
    for name, text in bands.items():
        words = re.sub(r"\([^)]*\)", " ", " ".join(text))  # a remark in brackets is no module
        drawn = set()
        for m in re.finditer(r"(\w+)/\s*\{([^}]*)\}|(\w+)/|(\w+)", words):
            if m.group(1):
                drawn |= {f"{m.group(1)}.{w.strip()}" for w in m.group(2).split(",") if w.strip()} | {m.group(1)}
            else:
                drawn.add(m.group(3) or m.group(4))
        there = set()
        for mod in mods:
            if layer(mod) == name and mod != f"demonet.{name}":
                rel = mod.split(".")[2:]
                there.add(".".join(rel))
        if f"demonet.{name}" in mods and name == "cli":
            there.add("__init__")  # the CLI's parser lives in its package's __init__
        there = {m for m in there if m.count(".") <= 1 and not m.endswith("__main__")}
        assert drawn == there, f"{name}/: drawn but not there {sorted(drawn - there)}, there but not drawn " \
                               f"{sorted(there - drawn)}"


def test_python_dash_m_on_an_old_path_runs_the_module_at_its_new_one():
    old = subprocess.run([sys.executable, "-m", "demonet.wire", "--stdout"], capture_output=True, text=True, timeout=60)
    new = subprocess.run([sys.executable, "-m", "demonet.contract.wire", "--stdout"], capture_output=True, text=True,
                         timeout=60)
    assert old.returncode == new.returncode == 0, old.stderr + new.stderr
    assert old.stdout == new.stdout and old.stdout.startswith("# ")
