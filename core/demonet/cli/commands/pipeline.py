"""CLI commands of the whole pipeline: learn, imitate.

``imitate`` runs the core's use case (:mod:`demonet.usecases.imitate`) with any robot (``--robot``; the
simulator by default: a robot implementation that declares the :class:`demonet.contract.interfaces.World`
capability, found through the plugin manager, never imported). ``demonstrate`` and ``demo`` are the simulation
kit's (a plugin's commands, hook ``demonet_commands``); ``--corrections auto`` has a correction filmed by the
plugin that answers ``demonet_film_correction`` (the kit's simulated demonstrator).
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


EXIT_OUTSIDE_NET = 4  # imitate: a block in a state no demonstration showed (situation.json says which)


def _imitate(args: argparse.Namespace) -> int:
    """Plan from the two pictures and have the robot (``--robot``; the simulator unless told) carry the plan out:
    the core's use case (demonet.usecases.imitate), the same for every robot."""
    from demonet.contract.interfaces import OnBus, capability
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
        on_bus = capability(robot, OnBus)
        if bus is not None and on_bus:
            on_bus.attach_bus(bus)  # a robot that talks to hardware: over this command's session on the cell
        try:
            return imitate(robot, args.model, args.initial or args.final, args.final, args.out, planner=args.planner,
                           vision=args.impl_vision, scenario=args.scenario, faults=faults, seed=args.seed,
                           resume=resume, name=name, stages=pm, goal_mode=args.goal,
                           recover=args.recover)
        finally:
            if on_bus:
                on_bus.close()  # what it opened itself (a session of its own when no bus was given)

    if not args.initial and not args.resume:
        raise ValueError("give --initial IMAGE (or --resume DIR)")
    if args.corrections == "auto" and not pm.pm.hook.demonet_film_correction.get_hookimpls():
        raise ValueError("--corrections auto needs a plugin that films corrections (hook demonet_film_correction: "
                         "the simulation kit, demonet-kit); none is installed")
    with watched(args.connect, args.cell, "imitate") as bus:
        result = run(bus, read_situation(args.resume) if args.resume else None, args.fault)
        faults, replans, corrections = list(result.get("faults", [])), int(result.get("replans", 0)), 0
        while result.get("situation") and args.corrections == "auto" and corrections < 3:
            # a person shows the way out (here the simulated demonstrator, filmed), it is learned like any
            # demonstration, and the imitation goes on from where it stopped
            from demonet.usecases.learn import learn

            corrections += 1
            film = pm.pm.hook.demonet_film_correction(situation_dir=str(args.out),
                                                      out=str(Path(args.out) / f"correction-{corrections}"))
            if not isinstance(film, dict) or not film.get("video"):
                raise ValueError("no plugin filmed the correction (hook demonet_film_correction answered "
                                 f"{type(film).__name__}); see {Path(args.out) / 'situation.json'}")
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

    s = sub.add_parser("imitate", help="plan from two pictures and have a robot carry the plan out (the simulator "
                                       "unless --robot says)")
    s.add_argument("model")
    s.add_argument("--robot", default=None, help="the robot implementation (default: the simulator, dmcontrol); "
                                                 "hardware: the arm behind a bridge on the cell (--connect, --cell)")
    s.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="an option of the robot (repeatable), e.g. looks=CAMERA|VIDEO|PICTURE for the hardware robot")
    s.add_argument("--initial", help="picture of the start (not with --resume)")
    s.add_argument("--final", required=True)
    s.add_argument("--goal", choices=["exact", "at-least"], default="exact",
                   help="exact (default): the goal picture is the whole goal, every block as it shows it; at-least: "
                        "each block it shows is where, and as, it shows it (on what, with nothing or what on it), "
                        "the blocks it does not show are free (a partial goal; docs/architecture.md)")
    s.add_argument("--out", required=True)
    s.add_argument("--planner", default=None, help="default: the installed default planner (dfs-tree)")
    s.add_argument("--impl-vision", default=None, help="the vision to read pictures with (default: the one "
                                                     "that learned the model)")
    s.add_argument("--scenario", help="start layout (scenario) matching the initial picture; default: from it")
    s.add_argument("--fault", action="append", default=[],
                   help="KIND@STEP[:ARG]: the simulated world goes wrong at that step (drop, knock, undo, swap; repeat "
                        "for more; ARG: where it lands, drop:FRACTION of the carry, knock:BLOCKS pushed), or "
                        "'random' with --seed; exit 4 when a block ends in a state nothing leads on from")
    s.add_argument("--seed", type=int, default=0, help="with --fault random: which draw")
    s.add_argument("--recover", choices=["schemas", "ask"], default="schemas",
                   help="a block off the net's places (dropped, knocked) or a marking no demonstration leads on "
                        "from: schemas (default): put back with the moves the net's transitions show, grounded for "
                        "the blocks as the robot sees them, a person asked only when none applies; ask: a person "
                        "is asked at once (situation.json, exit 4), the paper's own way")
    s.add_argument("--resume", metavar="DIR", help="go on from the situation an imitation stopped in (DIR/situation"
                                                   ".json), once a correction is learned into the model")
    s.add_argument("--corrections", choices=["ask", "auto"], default="ask",
                   help="ask (default): stop with exit 4 and situation.json; auto: film the correction with the "
                        "simulated demonstrator, learn it into MODEL, and go on")
    add_watch_args(s)



COMMANDS = {"learn": _learn, "imitate": _imitate}
