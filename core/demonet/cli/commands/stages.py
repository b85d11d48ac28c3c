"""The commands of the stages and the cell: plugins, run, router, status, plan, show."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
from pathlib import Path
from typing import Any

from demonet.contract.interfaces import STAGES, OnBus, capability
from .common import (INSECURE_HELP, EXIT_UNREACHABLE, _Insecure, add_bus_args, add_watch_args, bus_config,
                     catch_signals, parse_marking, parse_options, wait_for_signal)

def cmd_plugins(args: argparse.Namespace) -> int:
    from demonet.runtime.plugins import manager

    pm = manager()
    impls = [impl for stage, by_name in pm.table().items() for impl in by_name.values()]
    caps = [[c.__name__ for c in impl.provides] for impl in impls]  # a robot's declared capabilities
    rows = [(impl.stage, impl.name, f"{impl.distribution} {impl.version}",
             impl.summary + (f" (provides {', '.join(c)})" if c else "")) for impl, c in zip(impls, caps)]
    if args.json:
        print(json.dumps([{**dict(zip(("stage", "name", "distribution"), r)), "summary": impl.summary, "provides": c}
                          for r, impl, c in zip(rows, impls, caps)], indent=1))
    else:
        w = [max([len(r[i]) for r in rows] + [5]) for i in range(3)]
        print(f"{'stage':<{w[0]}}  {'name':<{w[1]}}  {'distribution':<{w[2]}}  summary")
        for r in rows:
            print(f"{r[0]:<{w[0]}}  {r[1]:<{w[1]}}  {r[2]:<{w[2]}}  {r[3]}")
        print("\nplugins: " + ", ".join(f"{i.name} ({i.distribution} {i.version})" for i in pm.plugins.values()))
    for problem in pm.problems:
        print(f"problem: {problem}", file=sys.stderr)
    return 1 if args.check and pm.problems else 0

log = logging.getLogger("demonet")


def cmd_run(args: argparse.Namespace) -> int:
    from demonet.runtime.bus import Bus
    from demonet.runtime.plugins import manager
    from demonet.runtime.runners import RUNNERS

    pm = manager()
    impl = args.impl or pm.default(args.stage)
    options = parse_options(args.option)
    if args.model:
        options.setdefault("model_dir", args.model)
    lock = None
    if args.stage in ("vision", "motion", "learner") and args.model:
        from demonet.domain.modelio import ModelLock

        # one writer of each part of a folder: a second stage of it (or a `learn` into it) is refused, named
        lock = ModelLock(args.model, (args.stage,), f"demonet run {args.stage}")
    obj = pm.create(args.stage, impl, options)
    if args.stage in ("vision", "motion", "learner") and args.model:
        from demonet.domain.modelio import record_stage

        Path(args.model).mkdir(parents=True, exist_ok=True)
        record_stage(args.model, args.stage, pm.get(args.stage, impl))  # which one makes this part of the model
    kwargs: dict[str, Any] = {"name": args.name or args.stage, "hooks": pm.pm.hook,
                              **RUNNERS[args.stage].host_options(impl=impl, model=args.model, options=options,
                                                                 stages=pm)}
    stop = threading.Event()
    with Bus(bus_config(args), cell=args.cell) as bus:
        if capability(obj, OnBus):
            obj.attach_bus(bus)  # a robot that talks to hardware over the cell uses the stage's session
        try:
            runner = RUNNERS[args.stage](bus, obj, **kwargs)
            catch_signals(stop)  # before its token: a stop asked for as soon as it shows is a clean one
            runner.start()
            print(f"demonet: {args.stage} stage '{impl}' running in cell {args.cell}", file=sys.stderr, flush=True)
            finished = getattr(runner, "finished", None)
            wait_for_signal(stop, (lambda: finished.is_set()) if finished is not None else None)
            runner.stop()
            runner.join(timeout=1.5)
            if runner.is_alive():
                log.warning("%s stage: a call was still in flight at the stop (%.1f s later)", args.stage, 1.5)
            error = getattr(runner, "error", "")
        finally:
            if capability(obj, OnBus):
                obj.close()  # what the robot opened itself (a camera it looks through), before the session goes
    if lock is not None:
        lock.release()
    if error:
        print(f"demonet: error: {error}", file=sys.stderr)
        return 1
    return 0


def cmd_router(args: argparse.Namespace) -> int:
    from demonet.runtime.bus import DEFAULT_ROUTER, Bus, BusConfig

    listen = args.listen or ([] if args.config else [DEFAULT_ROUTER])
    stop = threading.Event()
    with Bus(BusConfig(mode="router", listen=listen, connect=args.connect, config_file=args.config,
                       insecure=args.insecure or BusConfig().insecure)):
        print(f"demonet: zenoh router listening on {', '.join(listen) or 'the config endpoints'}",
              file=sys.stderr, flush=True)
        wait_for_signal(stop)
    return 0


def cmd_status(args: argparse.Namespace) -> int:
    import dataclasses

    from demonet.runtime.bus import Bus

    config = bus_config(args)
    if args.mode is None and args.config is None and not args.listen:
        # a one-shot question to the router, not a peer of the mesh (unless told to listen, as a peer does): a
        # new peer's queries go to the peers it has links to, and the links gossip opens to the stages come
        # over some milliseconds after the router's (a stage not yet linked is missed); a client asks the
        # router, which holds every token
        config = dataclasses.replace(config, mode="client")
    with Bus(config, cell=args.cell) as bus:
        if not bus.wait_connected(timeout=max(2.0, args.timeout)):
            raise ConnectionError(f"no zenoh router or peer answered at {', '.join(bus.config.connect)}")
        alive = bus.alive(timeout=args.timeout)
        from demonet.contract import messages as m

        launches = bus.query(bus.keys.launch("*"), None, m.LaunchStatus, timeout=args.timeout)
        insecure = bus.insecure(timeout=args.timeout)
        mine = list(bus.insecure_endpoints)
    given = [(ls.host, st) for ls in launches for st in ls.given_up]
    if args.json:
        print(json.dumps({"cell": args.cell, "alive": alive,
                          "launches": [m.to_builtins(ls) for ls in launches],
                          "given_up": [{"host": h, "stage": st.name, "message": st.message} for h, st in given],
                          "insecure": insecure, "this_session_insecure": mine}))
    else:
        print(f"cell {args.cell}: " + (", ".join(alive) if alive else "no stage alive"))
        for ls in launches:
            print(f"  launch on {ls.host}: " + ", ".join(f"{st.name} {st.state}" + (f" ({len(st.exits)} exits)"
                                                                                   if st.exits else "")
                                                         for st in ls.stages))
        for h, st in given:
            print(f"  given up on {h}: {st.name}: {st.message}")
        if insecure:
            print(f"  INSECURE (plain TCP beyond their host, --insecure): {', '.join(insecure)}")
        if mine:
            print(f"  INSECURE: this status session itself, over {', '.join(mine)} (--insecure)")
    return 0


def cmd_execute(args: argparse.Namespace) -> int:
    """Send a plan to the cell's robot stage and wait for it to be carried out (through restarts of the
    robot stage: :func:`demonet.runtime.remote.execute`)."""
    from demonet.contract import messages as m
    from demonet.runtime.bus import Bus
    from demonet.runtime.remote import execute

    from demonet.domain.modelio import check_id

    plan = [check_id(t, "transition") for arg in args.plan for t in arg.replace(",", " ").split()]
    if not plan:
        raise ValueError("give the plan's transitions, e.g. `demonet execute t1 t2 t3`")
    if args.id:
        check_id(args.id, "request id")
    req = m.ExecuteRequest(plan=plan, initial=parse_marking(args.initial_marking) if args.initial_marking else {},
                           goal=parse_marking(args.final_marking) if args.final_marking else {}, id=args.id or "",
                           goal_mode=args.goal)
    with Bus(bus_config(args), cell=args.cell) as bus:
        if not bus.wait_connected(timeout=5.0):
            raise ConnectionError(f"no zenoh router or peer answered at {', '.join(bus.config.connect)}")
        rep = execute(bus, req, timeout=args.timeout, stage=args.robot,
                      on_retry=lambda n: print(f"the robot stage is back: sending the plan again ({n})",
                                               file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps(m.to_builtins(rep)))
    else:
        for line in rep.steps:
            print(line)
        print(f"{'done' if rep.ok else 'not done'}: {rep.steps_done} step(s), {rep.replans} re-plan(s)"
              + (f": {rep.error}" if rep.error else ""))
    return 0 if rep.ok else 1


def cmd_plan(args: argparse.Namespace) -> int:
    from demonet.runtime.watch import watched

    if args.remote and not args.connect:
        raise ValueError("--remote asks the cell's planner stage: give --connect EP (and --cell C)")
    if not args.model and not (args.remote and args.initial_marking and args.final_marking):
        raise ValueError("give the MODEL folder (only --remote with --initial-marking/--final-marking needs none)")
    if not args.model and (args.pnml or args.pddl):
        raise ValueError("--pnml and --pddl write the MODEL's net: give the MODEL folder")
    with watched(args.connect, args.cell, "plan") as bus:
        return _plan(args, bus)


def _plan(args: argparse.Namespace, bus: Any = None) -> int:
    from demonet.contract.interfaces import Budget
    from demonet.domain.modelio import load_net
    from demonet.domain.petri import PlanningError
    from demonet.domain.planning import plan_goal
    from demonet.runtime.plugins import manager

    net = load_net(args.model) if args.model else None
    model_dir = (args.model if Path(args.model).is_dir() else str(Path(args.model).parent)) if args.model else ""
    scene = None
    if args.initial or args.final:  # from pictures: the use case decides the net, the markings and the planner
        from demonet.usecases.pictures import task_from_pictures

        task = task_from_pictures(model_dir, args.initial, args.final, planner=args.planner, vision=args.impl_vision,
                                  net=net, goal=args.goal)
        if args.remote and task.grounded:
            raise ValueError("a lifted model is grounded for each scene, and the cell's planner stage plans on the "
                             "learner's net: plan these pictures here (without --remote)")
        net, initial, final, args.planner, scene = task.net, task.initial, task.final, task.planner, task.grounding
    else:
        if not (args.initial_marking and args.final_marking):
            raise ValueError("give --initial/--final IMAGE or --initial-marking/--final-marking")
        initial, final = parse_marking(args.initial_marking), parse_marking(args.final_marking)
        if not args.remote:
            args.planner = args.planner or manager().default("planner")
    if args.pnml:
        from demonet.domain.files import atomic_write
        from demonet.domain.pnml import write_pnml

        shown = net
        if scene is not None:
            shown.initial_marking = dict(initial)
        atomic_write(Path(args.pnml), write_pnml(shown, name=Path(model_dir).name))
    if args.pddl:  # the task as PDDL, for classical planners (a grounded scene's net: demonet.domain.pddl)
        from demonet.domain.pddl import write_pddl

        for path in write_pddl(net, initial, final, args.pddl, goal=args.goal, name=Path(model_dir).name):
            print(f"demonet: wrote {path}", file=sys.stderr)
    from demonet.runtime.runners.planner import LIMITS, capped, marking_problem

    for name, marking in (("initial", initial), ("final", final)):  # the planner stage's limits, here too
        problem = marking_problem(name, marking, LIMITS.max_tokens)
        if problem:
            raise ValueError(problem)
    budget = capped(Budget(max_states=args.max_states, max_seconds=args.max_seconds, max_plans=args.max_plans),
                    LIMITS.caps)
    if args.remote:
        reply = _ask_planner_stage(bus, initial, final, budget, args)
        if not reply.ok:
            if args.json:
                print(json.dumps({"ok": False, "error": reply.error, "planner": reply.planner, "goal": reply.goal}))
            print(f"demonet: error: {reply.error}", file=sys.stderr)
            return EXIT_UNREACHABLE
        args.planner = reply.planner or args.planner
    else:
        planner = manager().create("planner", args.planner, {"model_dir": model_dir})
        try:  # a partial goal travels as a keyword, so that a planner that knows only exact goals still serves those
            reply = plan_goal(planner, net, initial, final, budget, args.goal, args.planner)
            manager().notify("demonet_plan_ready", "plan", reply=reply)
        except PlanningError as exc:
            if args.json:
                print(json.dumps({"ok": False, "error": str(exc), "planner": args.planner, "goal": args.goal}))
            print(f"demonet: error: {exc}", file=sys.stderr)
            return EXIT_UNREACHABLE
    from demonet.contract.messages import to_builtins

    doc = to_builtins(reply)
    doc.pop("schema", None)
    doc.pop("type", None)
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"{args.planner}: plan {' '.join(reply.plan) or '(nothing to do)'}"
              + (" (goal at-least: the places named hold at least those tokens)" if reply.goal != "exact" else ""))
        print("  shortest plans: " + "; ".join(" ".join(p) or "()" for p in reply.shortest_plans)
              + (" ..." if reply.shortest_plans_truncated else ""))
        print(f"  {reply.states_explored} markings explored in {reply.seconds:.4f} s")
    return 0


PLANNER_PATIENCE = 5.0  # s: for the planner stage's token to show, when plan --remote has just joined the cell


def _ask_planner_stage(bus: Any, initial: dict[str, int], final: dict[str, int], budget: Any,
                       args: argparse.Namespace) -> Any:
    """``plan --remote``: the task as a PlanRequest (its goal too) to the cell's planner stages on ``plan``, and
    the answer: a plan if one of them planned it (with ``--planner``, only that planner's host plans; the
    others refuse), else the first refusal."""
    from demonet.contract import messages as m

    # its liveliness token, seen by this session, is declared after its queryable: the query then reaches it
    if not bus.wait_alive([args.stage], timeout=PLANNER_PATIENCE):
        raise ConnectionError(f"no planner stage {args.stage!r} is alive on cell {args.cell!r} (start one: "
                              "`demonet run planner`; --stage names another)")
    bus.wait_queryable(bus.keys.plan, PLANNER_PATIENCE)  # and its queryable, should a router pass them apart
    req = m.PlanRequest(initial_marking=dict(initial), final_marking=dict(final), planner=args.planner or "",
                        max_plans=budget.max_plans, max_states=budget.max_states, max_seconds=budget.max_seconds,
                        goal=args.goal)
    replies, errors = bus.query_replies(bus.keys.plan, req, m.PlanReply, timeout=budget.max_seconds + 10.0)
    if not replies:
        raise ConnectionError(f"no planner stage answered on cell {args.cell!r}"
                              + (f": {errors[0]}" if errors else " (start one: `demonet run planner`)"))
    return next((r for r in replies if r.ok), replies[0])


def cmd_show(args: argparse.Namespace) -> int:
    from demonet.domain.draw import write_pictures
    from demonet.domain.modelio import load_net

    net = load_net(args.model)
    out = Path(args.out or (args.model if Path(args.model).is_dir() else Path(args.model).parent))
    marking = parse_marking(args.marking) if args.marking else None
    for path in write_pictures(net, out, marking):
        print(path)
    print(net.summary())
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    from demonet.contract.wire import KEYS, name_of, schema

    if not args.key:
        for k, use, req, rep, _qos in KEYS:
            kinds = " -> ".join(name_of(t) for t in (req, rep) if t is not None) or "-"
            print(f"{k:<22} {use:<17} {kinds}")
        return 0
    print(json.dumps(schema(args.key), indent=1))
    return 0


def cmd_acl(args: argparse.Namespace) -> int:
    from demonet.runtime.acl import HEADER, access_control, markdown_table, router_config

    if args.table:
        print(markdown_table())
    elif args.router_config:
        print(HEADER.replace('"default"', json.dumps(args.cell)) +
              json.dumps(router_config(args.cell, args.camera or None), indent=1))
    else:
        print(json.dumps(access_control(args.cell, args.camera or None), indent=1))
    return 0


def register(sub: Any) -> None:
    s = sub.add_parser("acl", help="the cell router's default-deny access control, per certificate identity")
    s.add_argument("--cell", default="default")
    s.add_argument("--camera", action="append", default=[], help="a camera name (default: front); repeat for more")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--router-config", action="store_true", help="the whole router config (TLS + access control)")
    g.add_argument("--table", action="store_true", help="identity x key x allowed roles, as docs/deploy.md shows")

    s = sub.add_parser("schema", help="the wire format: every key, or one key's JSON Schema (docs/wire.md)")
    s.add_argument("key", nargs="?", help="a key below demonet/<cell>/, e.g. observations or frames/front")

    s = sub.add_parser("plugins", help="list installed plugins and their implementations")
    s.add_argument("--json", action="store_true")
    s.add_argument("--check", action="store_true", help="exit 1 when a plugin failed to load or clashes")

    s = sub.add_parser("run", help="run one stage as a process")
    s.add_argument("stage", choices=list(STAGES))
    s.add_argument("--impl", help="implementation name (see `demonet plugins`)")
    s.add_argument("--name", help="liveliness name (default: the stage)")
    s.add_argument("--model", help="model folder (learner persists to it; planner/robot read it)")
    s.add_argument("--option", "-o", action="append", help="KEY=VALUE option for the implementation")
    add_bus_args(s)

    s = sub.add_parser("router", help="run a zenoh router (no Rust binary needed)")
    s.add_argument("--listen", action="append", default=[])
    s.add_argument("--connect", action="append", default=[])
    s.add_argument("--config")
    s.add_argument("--insecure", action=_Insecure, help=INSECURE_HELP)

    s = sub.add_parser("status", help="which stages of a cell are alive")
    s.add_argument("--timeout", type=float, default=1.0)
    s.add_argument("--json", action="store_true")
    add_bus_args(s)

    s = sub.add_parser("plan", help="plan from an initial to a final marking (or picture)")
    s.add_argument("model", nargs="?", help="model folder, model.json or .pnml (not needed by --remote with markings)")
    s.add_argument("--pnml", metavar="FILE", help="also write the net planned on as PNML (for a lifted model: the "
                                                  "net grounded for the pictures' scene, with their start marking)")
    s.add_argument("--initial", help="picture of the start")
    s.add_argument("--final", help="picture of the goal")
    s.add_argument("--initial-marking", help="e.g. p1=1,p2=1")
    s.add_argument("--final-marking", help="e.g. p4=1,p5=1")
    s.add_argument("--goal", choices=["exact", "at-least"], default="exact",
                   help="exact (default): the final marking is the whole marking, every place it does not name "
                        "empty; at-least: the places it names hold at least those tokens, the others are free")
    s.add_argument("--pddl", metavar="DIR", help="also write the task as PDDL (DIR/domain.pddl, problem.pddl; "
                                                 "actions.tsv maps actions to transitions) for a classical planner: "
                                                 "a net of at most one token a place, e.g. a grounded scene's")
    s.add_argument("--planner", default=None, help="default: the installed default planner (dfs-tree)")
    s.add_argument("--remote", action="store_true",
                   help="ask the cell's planner stage at --connect instead of planning here (a PlanRequest on "
                        "`plan`, with its --goal; the stage plans on the learner's net)")
    s.add_argument("--stage", default="planner", help="with --remote: the planner stage's liveliness name")
    s.add_argument("--impl-vision", default=None, help="the vision to read pictures with (default: the one "
                                                     "that learned the model)")
    s.add_argument("--json", action="store_true")
    s.add_argument("--max-plans", type=int, default=16, help="capped as the planner stage caps a request (cap_plans)")
    s.add_argument("--max-states", type=int, default=1_000_000, help="capped as the planner stage caps a request "
                                                                        "(cap_states)")
    s.add_argument("--max-seconds", type=float, default=30.0, help="capped as the planner stage caps a request "
                                                                     "(cap_seconds)")
    add_watch_args(s)

    s = sub.add_parser("show", help="draw the net and its reachability graph (SVG, PNG)")
    s.add_argument("model")
    s.add_argument("--out")
    s.add_argument("--marking")

    s = sub.add_parser("execute", help="have the cell's robot stage carry a plan out (sent again if it restarts)")
    s.add_argument("plan", nargs="+", help="the transitions, in order (e.g. t1 t2 t3, or t1,t2,t3)")
    s.add_argument("--initial-marking", help="where it starts (default: what the robot sees, or the net's)")
    s.add_argument("--final-marking", help="the goal (default: where the plan leads)")
    s.add_argument("--goal", choices=["exact", "at-least"], default="exact",
                   help="how the robot meets the goal, in its re-plans and at the end: exact (default), or at-least "
                        "(the places --final-marking names hold at least those tokens, the others are free)")
    s.add_argument("--id", help="the request's id (default: a fresh one); the same id again resumes or re-answers")
    s.add_argument("--robot", default="robot", help="the robot stage's liveliness name")
    s.add_argument("--timeout", type=float, default=30.0,
                   help="seconds without a robot stage taking the plan (default 30; a run in progress is not counted)")
    s.add_argument("--json", action="store_true")
    add_bus_args(s)


COMMANDS = {"acl": cmd_acl, "schema": cmd_schema, "plugins": cmd_plugins, "run": cmd_run, "router": cmd_router, "status": cmd_status, "plan": cmd_plan, "show": cmd_show,
            "execute": cmd_execute}
