"""A plugin adds commands to ``demonet`` (hook demonet_commands): the kit's demonstrate and demo are two; a
third party's is one more; a name already taken, a plugin that raises or answers the wrong type is refused
with a problem and the rest of the command line stands."""

from types import SimpleNamespace

import pytest

from demonet import hookimpl
from demonet.contract.interfaces import Command
from demonet.runtime import plugins


def _hello(args):
    print(f"hello, {args.who}")
    if args.who == "nobody":
        raise ValueError("nobody is there")
    return 0


good = SimpleNamespace(demonet_commands=hookimpl(lambda: [Command("hello", "say hello",
                                                                  lambda p: p.add_argument("who"), _hello)]))
clash = SimpleNamespace(demonet_commands=hookimpl(lambda: [Command("learn", "not the real learn", lambda p: None,
                                                                   lambda a: 0)]))
wrong = SimpleNamespace(demonet_commands=hookimpl(lambda: ["hello"]))


def boom():
    raise RuntimeError("broken")


broken = SimpleNamespace(demonet_commands=hookimpl(boom))


def bad_options(p):
    p.add_argument("--x")
    p.add_argument("--x")  # argparse refuses a second --x


clumsy = SimpleNamespace(demonet_commands=hookimpl(lambda: [Command("clumsy", "bad options", bad_options,
                                                                    lambda a: 0)]))


@pytest.fixture
def pm(monkeypatch):
    pm = plugins.PluginManager(load_entrypoints=False, extra=[("good", good), ("clash", clash), ("wrong", wrong), ("broken", broken),
                                                                  ("clumsy", clumsy)])
    monkeypatch.setattr(plugins, "_manager", pm)
    return pm


def test_a_plugins_command_runs_and_its_errors_are_one_line(pm, capsys):
    from demonet.cli import COMMANDS, main

    assert [c.name for c in pm.commands(taken=COMMANDS)] == ["clumsy", "hello"]
    problems = "\n".join(pm.problems)
    assert "command 'learn'" in problems and "clashes" in problems
    assert "'wrong'" in problems and "expected a list of demonet.contract.interfaces.Command" in problems
    assert "raised in demonet_commands: RuntimeError: broken" in problems
    assert main(["hello", "world"]) == 0  # (clumsy's options fail: it is left out, the rest stands)
    assert "command 'clumsy': its options failed: ArgumentError" in "\n".join(pm.problems)
    assert capsys.readouterr().out == "hello, world\n"
    assert main(["hello", "nobody"]) == 1
    assert capsys.readouterr().err.strip() == "demonet: error: nobody is there"


def test_the_kit_adds_demonstrate_and_demo_and_films_corrections():
    pm = plugins.PluginManager()
    names = {c.name: c for c in pm.commands()}
    assert {"demonstrate", "demo"} <= set(names)
    assert any(i.plugin_name == "kit" for i in pm.pm.hook.demonet_film_correction.get_hookimpls())


def test_corrections_auto_without_a_plugin_that_films_is_a_one_line_error(monkeypatch, tmp_path, capsys):
    from demonet.cli import main

    pm = plugins.PluginManager(load_entrypoints=False)
    monkeypatch.setattr(plugins, "_manager", pm)
    rc = main(["imitate", str(tmp_path), "--initial", "a.png", "--final", "b.png", "--out", str(tmp_path / "o"),
               "--robot", "none", "--corrections", "auto"])
    assert rc == 1
    assert "--corrections auto needs a plugin that films corrections" in capsys.readouterr().err
