"""CLI commands of the whole pipeline: learn, demonstrate, imitate, demo.

``demonstrate`` needs a simulator plugin: a robot implementation that declares the
:class:`demonet.contract.interfaces.World` capability, found through the plugin manager, never
imported. ``imitate`` runs the core's use case (:mod:`demonet.usecases.imitate`) with any
robot (``--robot``; the simulator by default).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from .common import add_watch_args


def _learn(args: argparse.Namespace) -> int:
    from demonet.domain.draw import write_pictures
    from demonet.usecases.learn import learn

    camera: dict[str, Any] | None = None
    on_source: Any = None
    if args.camera is not None:
        camera = {"device": args.camera, "idle": args.idle, "seconds": args.seconds}
        if not args.videos and not args.quiet:
            print("demonstrate in front of the camera; a pause of "
                  f"{args.idle:g} s (or Enter) ends a demonstration, Ctrl-C ends learning", flush=True)

        def on_live(src: Any) -> None:
            if getattr(src, "live", False) and sys.stdin is not None and sys.stdin.isatty():
                import threading

                def keys() -> None:
                    for _ in sys.stdin:
                        src.end_demo()

                threading.Thread(target=keys, daemon=True).start()

        on_source = on_live
    elif not args.videos:
        raise ValueError("give one or more videos, or --camera DEVICE")
    def check(res: Any) -> None:  # in the new revision, before it becomes the folder: nothing learned, nothing kept
        if not res.net.places or not (Path(res.model_dir) / "model.json").exists():
            raise ValueError(f"no model was written to {args.out}: in {res.frames} frames the vision saw no block "
                             f"go from one resting state to another")
        write_pictures(res.net, Path(res.model_dir))

    res = learn(args.videos, args.out, vision=args.impl_vision, motion=args.impl_motion, learner=args.impl_learner,
                model=args.model, quiet=args.quiet, record=args.record, camera=camera, on_source=on_source,
                cell=args.cell, connect=args.connect, check=check)
    print(f"learned from {len(res.videos)} video(s), {res.frames} frames in {res.seconds:.2f} s -> {args.out}")
    print(res.net.summary())
    return 0


def simulator(options: dict[str, Any] | None = None) -> Any:
    """The simulator: a robot that also films demonstrations (:meth:`PluginManager.simulator`)."""
    from demonet.runtime.plugins import manager

    return manager().simulator(options)


def _demonstrate(args: argparse.Namespace) -> int:
    if args.correct:
        paths = _film_correction(Path(args.correct), Path(args.out))
        for k, v in paths.items():
            print(f"{k}: {v}")
        return 0
    if args.blocks:
        paths = _film_scene(args)
    elif not args.scenario:
        raise ValueError("give a scenario, --blocks N (a scene), or --correct DIR")
    else:
        paths = _film(args, args.scenario, args.out)
    for k, v in paths.items():
        print(f"{k}: {v}")
    return 0


def _film(args: argparse.Namespace, scenario: str, out: str | Path) -> dict[str, Any]:
    from demonet.kit.conditions import conditions_for, with_look

    cond = with_look(conditions_for(args.conditions or [], seed=args.seed), getattr(args, "look", None),
                     getattr(args, "demonstrator", None))
    if args.fps:
        from dataclasses import replace

        cond = replace(cond, fps=args.fps)
    if args.renderer == "drawn":
        from demonet.kit.drawn import film
        from demonet.kit.scenario import load_scenario, parse_size

        w, h = parse_size(args.size) if args.size else (None, None)
        return film(load_scenario(scenario), out, cond, w, h)
    return simulator().demonstrate(scenario, out, size=args.size, conditions=cond)


def _film_scene(args: argparse.Namespace) -> dict[str, Any]:
    """``--blocks N``: a start layout (seeded) and a goal arrangement of it (demonet.kit.layouts), filmed as two
    scenarios without moves; their pictures are the scene's initial.png and final.png."""
    from demonet.kit.layouts import film_scene, scene

    sc = scene(args.blocks, args.seed, args.goal or f"tower:{args.blocks}",
               [c.strip() for c in args.colours.split(",")] if args.colours else None)
    return film_scene(sc, args.out, lambda scenario, folder: _film(args, scenario, folder))


EXIT_OUTSIDE_NET = 4  # imitate: a block in a state no demonstration showed (situation.json says which)


def _film_correction(situation_dir: Path, out: Path) -> dict[str, Any]:
    """The simulated demonstrator performs the correction of a situation, filmed (demonet.kit.recovery)."""
    import yaml

    from demonet.kit.recovery import correction_scenario, read_situation

    doc = correction_scenario(read_situation(situation_dir), name="correction")
    out.mkdir(parents=True, exist_ok=True)
    (out / "correction.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    return simulator().demonstrate(str(out / "correction.yaml"), out)


def _imitate(args: argparse.Namespace) -> int:
    """Plan from the two pictures and have the robot (``--robot``; the simulator unless told) carry the plan out:
    the core's use case (demonet.usecases.imitate), the same for every robot."""
    from demonet.runtime.plugins import manager
    from demonet.usecases.imitate import imitate
    from demonet.usecases.situation import from_json, read_situation
    from demonet.runtime.watch import watched
    from .common import parse_options

    pm = manager()
    name = args.robot or pm.simulator_name()

    def run(bus: Any, resume: Any, faults: list[str]) -> dict[str, Any]:
        robot = pm.create("robot", name, {"model_dir": args.model, "planner": args.planner,
                                          "vision": args.impl_vision, **parse_options(args.option)})
        if bus is not None and callable(getattr(robot, "attach_bus", None)):
            robot.attach_bus(bus)  # a robot that talks to hardware: over this command's session on the cell
        try:
            return imitate(robot, args.model, args.initial or args.final, args.final, args.out, planner=args.planner,
                           vision=args.impl_vision, scenario=args.scenario, faults=faults, seed=args.seed,
                           resume=resume, name=name, stages=pm)
        finally:
            close = getattr(robot, "close", None)  # a robot that opened a session of its own closes it
            if callable(close):
                close()

    if not args.initial and not args.resume:
        raise ValueError("give --initial IMAGE (or --resume DIR)")
    with watched(args.connect, args.cell, "imitate") as bus:
        result = run(bus, read_situation(args.resume) if args.resume else None, args.fault)
        faults, replans, corrections = list(result.get("faults", [])), int(result.get("replans", 0)), 0
        while result.get("situation") and args.corrections == "auto" and corrections < 3:
            # a person shows the way out (here the simulated demonstrator, filmed), it is learned like any
            # demonstration, and the imitation goes on from where it stopped
            from demonet.usecases.learn import learn

            corrections += 1
            film = _film_correction(Path(args.out), Path(args.out) / f"correction-{corrections}")
            learn([film["video"]], args.model, model=args.model, quiet=True)
            result = run(bus, from_json(result["situation"]), [])
            faults += result.get("faults", [])
            replans += int(result.get("replans", 0))
        result.update({"faults": faults, "replans": replans, "corrections": corrections})
        (Path(args.out) / "result.json").write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    if result.get("situation"):
        shown = Path(args.out) / "situation.png"
        shown = shown if shown.exists() else Path(args.out) / "situation.json"
        print(f"demonet: {result['situation']['problem']} (see {shown})", file=sys.stderr)
        return EXIT_OUTSIDE_NET
    return 0 if result.get("success") else 1


def _demo(args: argparse.Namespace) -> int:
    from demonet.kit.demo import run_demo

    return run_demo(Path(args.out), quick=args.quick, planners=[p for p in args.planners.split(",") if p])


def register(sub: Any) -> None:
    s = sub.add_parser("learn", help="learn a model folder from demonstration videos")
    s.add_argument("videos", nargs="*")
    s.add_argument("--camera", help="learn live from a camera: an OpenCV device index (0), a stream URL, or a "
                                    "video file played live at its real rate")
    s.add_argument("--idle", type=float, default=3.0, help="with --camera: seconds without motion that end a "
                                                          "demonstration (0: only Enter ends one)")
    s.add_argument("--seconds", type=float, default=0.0, help="with --camera: stop after this long (0: never)")
    s.add_argument("--out", required=True, help="the model folder to write")
    s.add_argument("--model", help="an existing model to add to")
    s.add_argument("--impl-vision", default=None, help="default: the installed default (som)")
    s.add_argument("--impl-motion", default=None, help="default: the installed default (dmp-ap)")
    s.add_argument("--impl-learner", default=None, help="default: the installed default (paper)")
    s.add_argument("--quiet", action="store_true")
    s.add_argument("--record", help="also record every message of the run to this MCAP file")
    add_watch_args(s)

    s = sub.add_parser("demonstrate", help="film a scenario in the simulator")
    s.add_argument("scenario", nargs="?", help="a scenario YAML file or the name of a shipped one")
    s.add_argument("--correct", metavar="DIR", help="film the correction of the situation imitate left in DIR "
                                                    "(situation.json): the block put back where the plan needs it")
    s.add_argument("--out", required=True)
    s.add_argument("--size", default=None, help="WIDTHxHEIGHT, e.g. 640x480")
    s.add_argument("--conditions", default="",
                   help="webcam conditions, comma-separated: light, shake, shadows, raised, skin, clutter, "
                        "timing, or all (default: a clean render)")
    s.add_argument("--seed", type=int, default=0, help="which draw of the conditions (and of a scene's layout)")
    s.add_argument("--blocks", type=int, default=0, help="a scene instead of a scenario: N blocks (up to 6) at "
                                                         "random table positions (--seed), and a goal picture")
    s.add_argument("--goal", default=None, help="with --blocks: tower:K, tower:K@free, tower:K@X, stacks:A,B,..., "
                                                "row, bridge (default: a tower of all the blocks)")
    s.add_argument("--colours", default=None, help="with --blocks: the blocks' colours, comma-separated (default: "
                                                   "red, green, blue, yellow, magenta, cyan, as many as blocks)")
    s.add_argument("--fps", type=int, default=None, help="frame rate (default: the scenario's)")
    s.add_argument("--look", default=None, help="how the blocks look: plain (default), muted, wood, printed")
    s.add_argument("--demonstrator", default=None,
                   help="who demonstrates: hand (default), glove[:COLOUR] (red, blue, yellow, black, white), "
                        "arm[:COLOUR] (a robot arm: white, grey, black)")
    s.add_argument("--renderer", choices=["sim", "drawn"], default="sim",
                   help="sim: the simulator's camera; drawn: the OpenCV renderer (demonet.drawn), not the simulator")

    s = sub.add_parser("imitate", help="plan from two pictures and have a robot carry the plan out (the simulator "
                                       "unless --robot says)")
    s.add_argument("model")
    s.add_argument("--robot", default=None, help="the robot implementation (default: the simulator, dmcontrol); "
                                                 "hardware: the arm behind a bridge on the cell (--connect, --cell)")
    s.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="an option of the robot (repeatable), e.g. looks=CAMERA|VIDEO|PICTURE for the hardware robot")
    s.add_argument("--initial", help="picture of the start (not with --resume)")
    s.add_argument("--final", required=True)
    s.add_argument("--out", required=True)
    s.add_argument("--planner", default=None, help="default: the installed default planner (dfs-tree)")
    s.add_argument("--impl-vision", default=None, help="the vision to read pictures with (default: the one "
                                                     "that learned the model)")
    s.add_argument("--scenario", help="start layout (scenario) matching the initial picture; default: from it")
    s.add_argument("--fault", action="append", default=[],
                   help="KIND@STEP: the simulated world goes wrong at that step (drop, knock, undo, swap; repeat for "
                        "more), or 'random' with --seed; exit 4 when a block ends in a state no demonstration showed")
    s.add_argument("--seed", type=int, default=0, help="with --fault random: which draw")
    s.add_argument("--resume", metavar="DIR", help="go on from the situation an imitation stopped in (DIR/situation"
                                                   ".json), once a correction is learned into the model")
    s.add_argument("--corrections", choices=["ask", "auto"], default="ask",
                   help="ask (default): stop with exit 4 and situation.json; auto: film the correction with the "
                        "simulated demonstrator, learn it into MODEL, and go on")
    add_watch_args(s)

    s = sub.add_parser("demo", help="the paper's section V end to end, beside the paper's results")
    s.add_argument("--out", default="demo-output")
    s.add_argument("--quick", action="store_true", help="skip the imitations")
    s.add_argument("--planners", default="", help="comma-separated (default: the paper's dfs-tree, bfs and astar)")


COMMANDS = {"learn": _learn, "demonstrate": _demonstrate, "imitate": _imitate, "demo": _demo}
