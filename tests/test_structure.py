"""The code's shape: no import cycle in core/ or plugins/, no plugin importing another, the core naming none."""

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ROOTS = [ROOT / "core"] + sorted(p for p in (ROOT / "plugins").iterdir() if p.is_dir())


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


def imports(mods: dict[str, tuple[Path, bool]]) -> dict[str, set[str]]:
    """module -> the demonet modules it imports anywhere in it (lazy imports in functions included), not
    counting its own ancestor packages (Python runs those first whatever the module does)."""
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for mod, (f, is_pkg) in mods.items():
        here = mod.split(".") if is_pkg else mod.split(".")[:-1]
        for node in ast.walk(ast.parse(f.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here[:len(here) - (node.level - 1)]
                    pkg = ".".join(base + ([node.module] if node.module else []))
                else:
                    pkg = node.module or ""
                targets = [f"{pkg}.{a.name}" if f"{pkg}.{a.name}" in mods else pkg for a in node.names]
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
        bad = [t for t in targets if t.split(".")[0] not in (top, "demonet")]
        assert not bad, f"{mod} imports {bad}"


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
