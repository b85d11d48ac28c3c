"""Driving the simulated arm: IK per waypoint into the position servos, the magnet ramped on and off."""

from __future__ import annotations

from typing import Callable

import numpy as np

from demonet_kit.arm import FRONT, HOME, READY

from .ik import ArmIK
from .parts import BLOCK, RAIL_RANGE
from .world import World

PAD = 0.0  # the tip site is the pad's lowest point
SAFE_Z = 0.17  # above every stack of three
READY_TIP = np.array([0.0, 0.0, SAFE_Z])  # above the table's centre, clear of every stack
# demonet.arm.READY is an IK solution for READY_TIP, pad down; HOME and FRONT come from there too
# Between home (hanging in front of the table edge) and the table the pad must not sweep through the
# blocks: it rises in joint space to FRONT (high, right, in front of every block), and from there moves
# in straight lines no lower than SAFE_Z. (The workspace close to the shoulder is hollow.)
FRONT_TIP = np.array([0.25, -0.08, 0.2])
REACH_TOL = 0.004  # m: a waypoint the IK puts the pad further from than this is out of the arm's reach
# The torso's rail (parts.NaoArm): the arm alone reaches ±0.24 m across the table at every level up to six
# (benchmarks/reach.py), but beyond ±0.18 a lift to the ceiling can turn its IK to another branch (a joint
# jumping 0.3 rad between waypoints, an elbow ending at its limit): so the torso follows the hand along its
# rail beyond ±RAIL_FREE (the paper cases' L and R at ±0.15 m, and everything between, move as they did
# without a rail; LL and RR at ±0.2 m, 0.04 m of rail) and only over the table, so that on the way home
# (in front of the table, FRONT_TIP) the torso is back at 0.
RAIL_FREE = 0.16
RAIL_SPEED = 0.2  # m/s: the torso's top speed along its rail (a waypoint waits for it: a torso thrown along
#                   the rail swings the arm, whose pad dipped 4.5 cm crossing above a tower and swept its top off)
RAIL_OVER = (FRONT_TIP[1], -0.04)  # y: the torso begins to follow at the first, fully at the second
# The hand's heading about the vertical is not the 5-joint arm's to choose (pad down takes five of its six
# degrees of freedom), so a block on the pad turns as the hand crosses the table: up to 45 degrees from
# one end to the other. Beside another block that turn sweeps its corner into it (a bridge's second foot
# set down a fifth of a block from the first: generalize.py --spread table, bridge3). The rail is the sixth
# degree of freedom: a step can choose where the torso stands at either end (:meth:`SimArm.stances`).
PAD_DOWN = 0.995  # the pad's normal this close to straight down (the IK's own test): flat on a block's top
STANCE_STEP = 0.02  # m: the torso's places tried along the rail
STANCE_COST = 25.0  # degrees of turn a metre of the torso away from rail_of's place is worth
TURN_OK = 6.0  # degrees (of a quarter turn): a block turned less than this clears a neighbour a fifth of a block off


def quarter(turn: float) -> float:
    """A turn about the vertical as a cube sees it (it looks the same every quarter turn): -45..45 degrees."""
    return float((turn + 45.0) % 90.0 - 45.0)


def rail_of(point: np.ndarray, offset: float = 0.0) -> float:
    """Where the torso stands on its rail while the pad is at ``point``: 0 within ±RAIL_FREE of the table's
    centre, beyond it as far out as the pad is (up to the rail's end), a continuous function of the point
    so that a path's rail moves are as smooth as the path; ``offset``: a step's stance, the torso that much
    farther along (over the table only, so that in front of it, on the way home, the torso is back at 0)."""
    x, y = float(point[0]), float(point[1])
    over = np.sign(x) * max(0.0, abs(x) - RAIL_FREE) + offset
    weight = min(1.0, max(0.0, (y - RAIL_OVER[0]) / (RAIL_OVER[1] - RAIL_OVER[0])))
    return float(np.clip(over * weight, -RAIL_RANGE, RAIL_RANGE))


class OutOfReach(RuntimeError):
    """The arm cannot put its pad where a move needs it (``point``, ``error`` metres short)."""

    def __init__(self, message: str, point: np.ndarray, error: float):
        super().__init__(message)
        self.point, self.error = np.asarray(point, float), float(error)


class SimArm:
    """The arm interface the executor talks to (the hardware stub offers the same calls)."""

    def __init__(self, world: World, record: Callable[[], None] | None = None, frame_dt: float = 1 / 30):
        if world.arm is None:
            raise ValueError("this world has no arm")
        self.world = world
        ph = world.physics
        self.ik = ArmIK(ph.model.ptr, [ph.bind(j).element_id for j in world.arm.joints],
                        ph.bind(world.arm.tip).element_id, ph.bind(world.arm.hand).element_id,
                        rail_id=None if world.arm.rail is None else ph.bind(world.arm.rail).element_id)
        self.has_rail = world.arm.rail is not None
        self.q = np.array(world.arm_joints.qpos, float)
        self.base = float(world.rail_joint.qpos[0]) if self.has_rail else 0.0  # the torso's place, as commanded
        self._ramp = (self.base, self.base)  # the rail's command over the next step: from, to
        self.offset = 0.0  # the step's stance: the torso this far along its rail from rail_of's place (stances)
        self.record = record
        self.frame_dt = frame_dt
        self._since = 0.0
        self.max_error = 0.0

    def _step(self, seconds: float) -> None:
        dt = self.world.physics.model.opt.timestep
        n = max(1, int(round(seconds / dt)))
        r0, r1 = self._ramp
        data, brake = self.world.physics.data, self.world.rail_brake
        if r0 != r1:  # (never without a rail: its place is always 0)
            data.eq_active[brake] = 0  # the brake off while the rail moves the torso
        for i in range(n):
            if r0 != r1:  # the rail's command ramped over the step, not thrown at its servo at once
                self.world.rail.ctrl = r0 + (r1 - r0) * (i + 1) / n
            self.world.step(1)
            self._since += dt
            if self.record is not None and self._since >= self.frame_dt - 1e-9:
                self._since = 0.0
                self.record()
        if r0 != r1:  # and on again where it was to go
            self.world.physics.model.eq_data[brake][0] = r1
            data.eq_active[brake] = 1
        self._ramp = (r1, r1)

    def tip(self) -> np.ndarray:
        return np.array(self.world.physics.bind(self.world.arm.tip).xpos, float)

    def solve(self, point: np.ndarray, q0: np.ndarray, iters: int,
              offset: float | None = None) -> tuple[np.ndarray, float, float]:
        """The joints (the torso on its rail where :func:`rail_of` puts it, ``offset`` or the step's stance
        farther) for the pad at ``point``, pad down; (q, IK error, the rail's place). Nothing moves."""
        base = rail_of(point, self.offset if offset is None else offset) if self.has_rail else 0.0
        q, err = self.ik.solve(np.asarray(point, float), q0, iters=iters, base=base)
        return q, err, base

    def _command(self, q: np.ndarray, base: float) -> None:
        """Joint angles and the torso's place to go to (the rail's command is ramped there over the next step)."""
        self._ramp = (self.base, base)
        self.q, self.base = q, base
        self.world.arm_actuators.ctrl[:] = q

    def follow(self, points: np.ndarray, seconds: float, stop_above: float | None = None,
               offsets: np.ndarray | None = None) -> float:
        """Move the tip through ``points`` (N x 3, pad facing down) in ``seconds``; returns the worst IK error.
        ``stop_above``: an IK error larger than this stops the arm where it is (:class:`OutOfReach`): it never
        swings on toward a point it cannot reach. ``offsets``: the stance at each point (a carry from one
        end's stance to the other's); the last one is the stance from then on."""
        worst = 0.0
        per = seconds / max(1, len(points))
        for i, p in enumerate(points):
            if offsets is not None:
                self.offset = float(offsets[i])
            q, err, base = self.solve(p, self.q, iters=60)
            if stop_above is not None and err > stop_above:
                q, err, base = self.solve(p, self.q, iters=300)  # (a harder point: more steps)
                if err > stop_above:
                    self.max_error = max(self.max_error, err)
                    raise OutOfReach(f"the arm stopped: it reaches {1000 * err:.0f} mm short of "
                                     f"{np.round(p, 3).tolist()}", p, err)
            worst = max(worst, err)
            wait = abs(base - self.base) / RAIL_SPEED
            self._command(q, base)
            self._step(max(per, wait))
        self.max_error = max(self.max_error, worst)
        return worst

    def move_to(self, target: np.ndarray, seconds: float, samples: int = 40, stance: float | None = None) -> float:
        """Straight-line interpolation from where the tip is (the paper's grasp and release motions); ``stance``:
        the torso's offset on arrival, ramped there along the way."""
        start = self.tip()
        s = np.linspace(0, 1, samples)[:, None]
        s = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        offsets = None if stance is None else self.offset + (stance - self.offset) * s[:, 0]
        return self.follow(start + (np.asarray(target) - start) * s, seconds, offsets=offsets)

    def _joints_to(self, q: np.ndarray, seconds: float) -> None:
        """A move in joint space (between home and FRONT, in front of the table: the torso stays)."""
        start = self.q.copy()
        n = max(2, int(seconds / 0.02))
        for a in np.linspace(0, 1, n):
            self._command(start + (q - start) * (10 * a ** 3 - 15 * a ** 4 + 6 * a ** 5), self.base)
            self._step(seconds / n)

    def reach_error(self, points: list[np.ndarray], high: float = SAFE_Z,
                    offsets: list[float] | None = None) -> tuple[float, np.ndarray | None]:
        """Before moving: the worst IK error along a move's waypoints (``points``, in the order the arm goes
        through them, after :meth:`approach`'s way in at height ``high``; ``offsets``: the stance at each),
        solved on the IK's own data from the pose the arm leaves home by; (error, the worst point). Nothing
        moves."""
        q = FRONT.copy() if np.linalg.norm(self.q - HOME) < 0.05 else self.q.copy()
        way = ([np.array([FRONT_TIP[0], FRONT_TIP[1], high])] if high > SAFE_Z else []) + [np.array([0.0, 0.0, high])]
        offsets = [0.0] * len(points) if offsets is None else list(offsets)
        worst, where = 0.0, None
        for p, off in zip(way + [np.asarray(p, float) for p in points], [0.0] * len(way) + offsets):
            q, err, _ = self.solve(p, q, iters=200, offset=off)
            if err > worst:
                worst, where = err, p
        return worst, where

    def transit(self, points: list[np.ndarray], offsets: list[float], high: float = SAFE_Z,
                home_high: float | None = None) -> tuple[float, float]:
        """Before moving: a dry run of a whole step as the arm will move it, from FRONT over to ``points`` (the
        move's waypoints, ``offsets`` the stance at each) and home again (at ``home_high``, else ``high``), a
        sample every centimetre solved as :meth:`follow` solves it (from the pose before, 60 iterations; among
        the move's own waypoints a point missed by 8 mm again with 300, as the carry does); (the worst IK error, the hand's turn
        from the first of ``points`` to the last, as a cube sees it). Where the torso stands off its usual
        place a waypoint can be in reach and the way to it not (the IK turning to another branch part way),
        which :meth:`reach_error`'s waypoints alone do not show; and the IK's branch along the way, not a
        solution found for the end alone, is the heading the hand has there. Nothing moves."""
        pts = [np.asarray(p, float) for p in points]
        if len(pts) < 2 or len(offsets) != len(pts):
            raise ValueError("transit: two waypoints or more, a stance for each")
        first, last = pts[0], pts[-1]
        back = high if home_high is None else home_high
        over = [np.array([FRONT_TIP[0], FRONT_TIP[1], high])] if high > SAFE_Z else []
        over_out = [np.array([FRONT_TIP[0], FRONT_TIP[1], back])] if back > SAFE_Z else []
        way_in = [FRONT_TIP, *over, np.array([0.0, 0.0, high]), np.array([first[0], first[1], max(first[2], high)])]
        way_out = [last + np.array([0.0, 0.0, 0.05]), np.array([last[0], last[1], max(last[2] + 0.05, back)]),
                   np.array([0.0, 0.0, back]), *over_out, FRONT_TIP]
        keys = way_in + pts + way_out
        offs = [0.0] * (len(way_in) - 1) + [offsets[0]] + list(offsets) + [offsets[-1]] * 2 + [0.0] * (len(way_out) - 2)
        q, worst, at = FRONT.copy(), 0.0, {}
        ends = {len(way_in): "first", len(way_in) + len(pts) - 1: "last"}
        own = range(len(way_in), len(way_in) + len(pts) - 1)  # the segments between the move's own waypoints
        for i, (a, b, oa, ob) in enumerate(zip(keys, keys[1:], offs, offs[1:])):
            if i in ends:
                at[ends[i]] = self.ik.heading(q, rail_of(a, oa) if self.has_rail else 0.0)
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / 0.01)))
            for k in range(1, n + 1):
                p, off = a + (b - a) * k / n, oa + (ob - oa) * k / n
                q1, err, _ = self.solve(p, q, iters=60, offset=off)
                if err > 2 * REACH_TOL and i in own:  # (follow's carry solves such a point again, longer)
                    q1, err, _ = self.solve(p, q, iters=300, offset=off)
                q, worst = q1, max(worst, err)
        return worst, abs(quarter(at["last"] - at["first"]))

    def stances(self, g0: np.ndarray, g1: np.ndarray) -> tuple[float, list[tuple[float, float, float]]]:
        """Where the torso could stand (offsets along its rail from :func:`rail_of`'s place) to take a block with
        the pad at ``g0`` and set it down with the pad at ``g1`` turned as little as it can be, as a cube sees it
        (:func:`quarter`): (the turn with the torso where it usually stands, [(turn, offset at g0, offset at
        g1), ...] best first, a metre of the torso off its usual place worth STANCE_COST degrees, only those
        that turn it less). Both ends reached with the pad down; the way between is the caller's to check
        (:meth:`transit`). Nothing moves."""
        def turns(g: np.ndarray) -> tuple[float, list[tuple[float, float]]]:
            q, err, base = self.solve(g, READY, iters=300, offset=0.0)
            usual = self.ik.heading(q, base)
            found = []
            for b in np.arange(-RAIL_RANGE, RAIL_RANGE + 1e-9, STANCE_STEP) if self.has_rail else []:
                if abs(float(g[0]) - b) > RAIL_FREE + 1e-9:  # (the arm reaches farther, but turns branches there)
                    continue
                qq, e = self.ik.solve(np.asarray(g, float), q, iters=300, base=float(b))
                if e <= REACH_TOL / 2 and self.ik.forward(qq, float(b))[1][2] < -PAD_DOWN:  # reached, pad down
                    found.append((float(b) - base, self.ik.heading(qq, float(b))))
            return usual, found

        h0, at0 = turns(g0)
        h1, at1 = turns(g1)
        usual = abs(quarter(h1 - h0))
        options = sorted((abs(quarter(b - a)) + STANCE_COST * (abs(o0) + abs(o1)), abs(quarter(b - a)), o0, o1)
                         for o0, a in at0 for o1, b in at1)
        return usual, [(turn, o0, o1) for cost, turn, o0, o1 in options if cost < usual]

    def approach(self, target: np.ndarray, seconds: float = 1.6, high: float = SAFE_Z) -> float:
        """From home up to FRONT, over to the ready pose above the table's centre, then over ``target``;
        ``high``: the height the hand crosses the table at (above every stack: SAFE_Z clears three). The step's
        stance (``offset``) is taken on the way from the ready pose over the target: the way in from home is
        the same whatever it is (close in front of the shoulder the workspace is hollow)."""
        target = np.asarray(target, float)
        stance, self.offset = self.offset, 0.0
        if np.linalg.norm(self.q - HOME) < 0.05:
            self._joints_to(FRONT, seconds * 0.35)
        err = 0.0
        if high > SAFE_Z:  # up beside the table first (FRONT's x), then across above the stacks
            err = self.move_to(np.array([FRONT_TIP[0], FRONT_TIP[1], high]), *climb(self.tip()[2], high, seconds * 0.25))
        err = max(err, self.move_to(np.array([0.0, 0.0, high]), seconds * 0.25))
        err = max(err, self.move_to(np.array([target[0], target[1], max(target[2], high)]), seconds * 0.2, stance=stance))
        return max(err, self.move_to(target, *climb(high, target[2], seconds * 0.2)))

    def touching(self) -> bool:
        """Does the magnet pad touch a block?"""
        ph = self.world.physics
        pad = ph.bind(self.world.arm.pad).element_id
        d = ph.data
        for i in range(d.ncon):
            c = d.contact[i]
            if (c.geom1 == pad or c.geom2 == pad) and c.dist < 0.003:  # within the adhesion margin
                return True
        return False

    def descend_until_contact(self, target: np.ndarray, extra: float = 0.015, seconds: float = 0.5) -> bool:
        """A guarded move: down toward ``target`` and on by up to ``extra`` until the pad touches."""
        start = self.tip()
        end = np.asarray(target, float) - np.array([0.0, 0.0, extra])
        n = 30
        for a in np.linspace(0, 1, n)[1:]:
            p = start + (end - start) * a
            q, _, base = self.solve(p, self.q, iters=40)
            self._command(q, base)
            self._step(seconds / n)
            if self.touching():
                self.move_to(self.tip() - np.array([0, 0, 0.002]), 0.08, samples=3)
                return True
        for _ in range(20):  # the servos lag the command: give them time to arrive
            self._step(0.02)
            if self.touching():
                return True
        return False

    def home(self, seconds: float = 1.2, high: float = SAFE_Z) -> None:
        """Up clear of every stack (``high``), to FRONT, then hang down out of the camera's view (the torso back
        from the step's stance on the way to the ready pose)."""
        tip = self.tip()
        if tip[2] < high:
            self.move_to(np.array([tip[0], tip[1], high]), *climb(tip[2], high, seconds * 0.2))
        if high > SAFE_Z:  # across above the stacks, and down beside the table (FRONT's x)
            self.move_to(np.array([0.0, 0.0, high]), seconds * 0.3, stance=0.0)
            self.move_to(np.array([FRONT_TIP[0], FRONT_TIP[1], high]), seconds * 0.3)
            self.move_to(FRONT_TIP, *climb(high, FRONT_TIP[2], seconds * 0.2))
        else:
            self.move_to(READY_TIP, seconds * 0.2, stance=0.0)
            self.move_to(FRONT_TIP, seconds * 0.25)
        self._joints_to(HOME, seconds * 0.35)

    def magnet(self, on: bool, seconds: float = 0.25) -> None:
        """Ramp the electromagnet (a step tears the pad off the block or flings it)."""
        a, b = (0.0, 1.0) if on else (1.0, 0.0)
        n = 10
        for v in np.linspace(a, b, n):
            self.world.magnet.ctrl = v
            self._step(seconds / n)

    def settle(self, seconds: float) -> None:
        self._step(seconds)


def climb(z0: float, z1: float, seconds: float, per_metre: float = 6.0, step: float = 0.015) -> tuple[float, int]:
    """Seconds and waypoints (``move_to``'s) of a vertical move from height ``z0`` to ``z1``: at least
    ``seconds``, ``per_metre`` s a metre and a waypoint every ``step`` m (a long fast lift loses the block
    from the magnet)."""
    h = abs(float(z1) - float(z0))
    return max(seconds, per_metre * h), max(10, int(h / step))


def grasp_point(block_centre: np.ndarray) -> np.ndarray:
    """Where the tip goes to hold a block by its top face."""
    return np.asarray(block_centre, float) + np.array([0.0, 0.0, BLOCK / 2 + PAD])
