"""The kit's commands: ``demonet demonstrate`` (film a scenario, a scene or a correction: the simulator's
camera through its World capability, or the drawn renderer) and ``demonet demo`` (the paper's section V end to
end). Added to ``demonet`` through the hook ``demonet_commands`` (:mod:`.hooks`); the simulator is found through
the plugin manager, never imported."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def simulator(options: dict[str, Any] | None = None) -> Any:
    """The simulator: a robot that also films demonstrations (:meth:`PluginManager.simulator`)."""
    from demonet.runtime.plugins import manager

    return manager().simulator(options)


def demonstrate(args: argparse.Namespace) -> int:
    if args.correct:
        paths = film_correction(Path(args.correct), Path(args.out))
    elif args.blocks:
        paths = film_scene(args)
    elif not args.scenario:
        raise ValueError("give a scenario, --blocks N (a scene), or --correct DIR")
    else:
        paths = film(args, args.scenario, args.out)
    for k, v in paths.items():
        print(f"{k}: {v}")
    return 0


def film(args: argparse.Namespace, scenario: str, out: str | Path) -> dict[str, Any]:
    from .conditions import conditions_for, with_look

    cond = with_look(conditions_for(args.conditions or [], seed=args.seed), getattr(args, "look", None),
                     getattr(args, "demonstrator", None))
    if args.fps:
        from dataclasses import replace

        cond = replace(cond, fps=args.fps)
    if args.renderer == "drawn":
        from .drawn import film as drawn_film
        from .scenario import load_scenario, parse_size

        w, h = parse_size(args.size) if args.size else (None, None)
        return drawn_film(load_scenario(scenario), out, cond, w, h)
    return simulator().demonstrate(scenario, out, size=args.size, conditions=cond)


def film_scene(args: argparse.Namespace) -> dict[str, Any]:
    """``--blocks N``: a start layout (seeded) and a goal arrangement of it (:mod:`.layouts`), filmed as two
    scenarios without moves; their pictures are the scene's initial.png and final.png."""
    from .layouts import film_scene as film_layouts, scene

    sc = scene(args.blocks, args.seed, args.goal or f"tower:{args.blocks}",
               [c.strip() for c in args.colours.split(",")] if args.colours else None, spread=args.spread)
    return film_layouts(sc, args.out, lambda scenario, folder: film(args, scenario, folder))


def film_correction(situation_dir: Path, out: Path) -> dict[str, Any]:
    """The simulated demonstrator performs the correction of a situation, filmed (:mod:`.recovery`)."""
    import yaml

    from .recovery import correction_scenario, read_situation

    doc = correction_scenario(read_situation(situation_dir), name="correction")
    out.mkdir(parents=True, exist_ok=True)
    (out / "correction.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    return simulator().demonstrate(str(out / "correction.yaml"), out)


def demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    return run_demo(Path(args.out), quick=args.quick, planners=[p for p in args.planners.split(",") if p])


def demonstrate_arguments(s: argparse.ArgumentParser) -> None:
    s.add_argument("scenario", nargs="?", help="a scenario YAML file or the name of a shipped one")
    s.add_argument("--correct", metavar="DIR", help="film the correction of the situation imitate left in DIR "
                                                    "(situation.json): the block put back where the plan needs it")
    s.add_argument("--out", required=True)
    s.add_argument("--size", default=None, help="WIDTHxHEIGHT, e.g. 640x480")
    s.add_argument("--conditions", default="",
                   help="webcam conditions, comma-separated: light, shake, shadows, raised, skin, clutter, "
                        "timing, or all (default: a clean render); and front (the camera in front of the "
                        "table, raised 10-20 degrees), with any of them")
    s.add_argument("--seed", type=int, default=0, help="which draw of the conditions (and of a scene's layout)")
    s.add_argument("--blocks", type=int, default=0, help="a scene instead of a scenario: N blocks (up to 6) at "
                                                         "random table positions (--seed), and a goal picture")
    s.add_argument("--goal", default=None, help="with --blocks: tower:K, tower:K@free, tower:K@X, stacks:A,B,..., "
                                                "row, bridge (default: a tower of all the blocks)")
    s.add_argument("--colours", default=None, help="with --blocks: the blocks' colours, comma-separated (default: "
                                                   "red, green, blue, yellow, magenta, cyan, as many as blocks)")
    s.add_argument("--spread", choices=["table"], default="",
                   help="with --blocks: table lays the blocks out over the whole table the wide lens sees, the "
                        "outermost two at its edges (default: within 4.2 block widths of the centre)")
    s.add_argument("--fps", type=int, default=None, help="frame rate (default: the scenario's)")
    s.add_argument("--look", default=None, help="how the blocks look: plain (default), muted, wood, printed")
    s.add_argument("--demonstrator", default=None,
                   help="who demonstrates: hand (default), glove[:COLOUR] (red, blue, yellow, black, white), "
                        "arm[:COLOUR] (a robot arm: white, grey, black), nao (the simulator's own arm, under "
                        "physics)")
    s.add_argument("--renderer", choices=["sim", "drawn"], default="sim",
                   help="sim: the simulator's camera; drawn: the OpenCV renderer (demonet_kit.drawn), not the "
                        "simulator")


def demo_arguments(s: argparse.ArgumentParser) -> None:
    s.add_argument("--out", default="demo-output")
    s.add_argument("--quick", action="store_true", help="skip the imitations")
    s.add_argument("--planners", default="", help="comma-separated (default: the paper's dfs-tree, bfs and astar)")
