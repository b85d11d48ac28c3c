"""Driving the JACO: inverse kinematics per waypoint (dm_control's ``qpos_from_site_pose``, on a copy of the
physics so that solving never disturbs the simulation), a joint-space position loop over the arm's own velocity
actuators (with the gravity its joints feel fed forward, as the JACO's firmware does), and the three fingers
closed and opened by their velocity actuators. Nothing holds a block but the fingers' contacts and friction.

The grasp is a top grasp: the hand points straight down and its fingers close along y (the thumb, finger 1,
from behind; fingers 2 and 3 from the camera's side). Why top, not side: blocks stand side by side along x with
a centimetre between them (the 3-block task's CL and CR), so fingers closing along x, or a palm coming from the
side, would hit the neighbour; along y nothing stands in front of or behind a block. And the fingers hold a
block by its upper half, so it can be set down on a block (or across two) without a finger reaching below its
bottom face, and taken off a stack without touching the block under it.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from demonet_kit.scene import BLOCK  # first: it sets MUJOCO_GL=egl (headless) before dm_control is imported
from dm_control.utils import inverse_kinematics as ik  # noqa: E402

from .world import RAIL_RANGE, JacoWorld

DOWN = np.array([0.0, 0.70710678118, 0.70710678118, 0.0])  # the grip site pointing straight down, fingers along y
GRIP = np.array([0.0, -0.012, 0.020])  # m: the grip site from a held block's centre: 2 cm above it (the
# fingertips reach 4.4 cm below the site, so they end 3 mm above the block's bottom face: clear of what it is set
# on), and 12 mm toward the camera (the thumb and the two fingers meet 12 mm behind the site)
HOME_TIP = np.array([0.0, 0.22, 0.36])  # parked above and behind the blocks: out of the camera's view
SAFE_Z = 0.22  # the grip site's height crossing the table: a block held above a stack of three clears it
HOME_SEED = np.array([2.819, 3.275, 0.651, 6.13, 0.6, 1.095])  # joint angles near HOME_TIP (an IK seed)
REACH_X = 0.275  # m: how far across the table the hand reaches, pointing down (measured; either side), from
#                  where the carriage stands on its rail (rail_of)
RAIL_SPEED = 0.2  # m/s: the carriage's top speed along its rail (thrown faster, it swings the arm)
REACH_Z = (0.0, 0.37)  # m: the grip site's lowest and highest reach over the table
KP = 20.0  # 1/s: the position loop's gain (joint error to velocity command)
FINGER_SPEED = 2.0  # rad/s commanded to the fingers closing or opening
LIMITED = {1: (0.820305, 5.462881), 2: (0.331613, 5.951573)}  # joint_2, joint_3 ranges (the others turn freely)


class Unreachable(RuntimeError):
    """A point the hand cannot reach pointing down (outside the workspace, or no IK solution)."""


class Slipped(RuntimeError):
    """The block is not in the fingers: they do not touch it, or it did not rise (or move) with the hand."""



RAIL_FREE = 0.2  # m: within ±this of the table's centre (every paper case) the carriage stays at 0


def rail_of(point: np.ndarray) -> float:
    """Where the carriage stands on its rail while the grip site is at ``point``: 0 within ±RAIL_FREE, beyond it
    as far out as the hand is (up to the rail's end); continuous, so a path's rail moves are as smooth as it."""
    x = float(point[0])
    return float(np.clip(np.sign(x) * max(0.0, abs(x) - RAIL_FREE), -RAIL_RANGE, RAIL_RANGE))


def in_workspace(p: np.ndarray, base: float | None = None) -> bool:
    """Is ``p`` (a grip-site target, metres) inside the box the hand reaches pointing down, the carriage at
    ``base`` on its rail (None: where :func:`rail_of` puts it)?"""
    p = np.asarray(p, float)
    base = rail_of(p) if base is None else base
    return bool(abs(p[0] - base) <= REACH_X and -0.06 <= p[1] <= 0.25 and REACH_Z[0] <= p[2] <= REACH_Z[1])


class JacoArmDriver:
    """The arm interface the robot talks to."""

    def __init__(self, world: JacoWorld, record: Callable[[], None] | None = None, frame_dt: float = 1 / 30):
        if world.arm is None:
            raise ValueError("this world has no arm")
        self.world = world
        ph = world.physics
        self.joints = ph.bind(world.arm.joints)
        self.actuators = ph.bind(world.arm.actuators)
        self.fingers = ph.bind(world.hand.joints)
        self.finger_act = ph.bind(world.hand.actuators)
        self._dofs = np.array(self.joints.dofadr)
        self._kv = np.array(ph.model.actuator_gainprm[self.actuators.element_id, 0])
        self._vmax = np.array(self.actuators.ctrlrange)[:, 1]
        self.site = world.hand.grip_site.full_identifier
        self._names = [j.full_identifier for j in world.arm.joints]
        self._ik = ph.copy(share_model=True)
        self._ik_joints = self._ik.bind(world.arm.joints)
        self.rail = ph.bind(world.rail_servo_element)
        self._ik_rail = self._ik.bind(world.rail_joint_element)
        self.base = 0.0  # the carriage's place on its rail, as commanded
        self._finger_geoms = {ph.bind(g).element_id: int(g.name[-1]) for g in world.hand.finger_geoms}
        self._hand_geoms = set(self._finger_geoms) | {ph.bind(g).element_id for g in world.hand.hand_geom}
        self.record = record
        self.frame_dt = frame_dt
        self._since = 0.0
        self.max_error = 0.0
        self._finger_cmd = -FINGER_SPEED
        q, err = self.solve(HOME_TIP, HOME_SEED)
        self.joints.qpos[:] = q
        self.q = q.copy()  # the joint angles commanded
        self.fingers.qpos[:] = np.array(self.fingers.range)[:, 0]
        ph.forward()

    # ------------------------------------------------------------------ IK
    def solve(self, target: np.ndarray, seed: np.ndarray | None = None, base: float = 0.0) -> tuple[np.ndarray, float]:
        """Joint angles putting the grip site at ``target`` pointing down, from ``seed`` (the last command), the
        carriage at ``base`` on its rail (set, not solved); returns (q, position error in metres). Raises
        :class:`Unreachable` for a solution outside the limits."""
        self._ik_joints.qpos[:] = self.q if seed is None else seed
        self._ik_rail.qpos[:] = base
        r = ik.qpos_from_site_pose(self._ik, self.site, target_pos=np.asarray(target, float), target_quat=DOWN,
                                   joint_names=self._names, max_steps=100, tol=1e-10, inplace=True)
        q = np.array(self._ik_joints.qpos, float)
        err = float(np.linalg.norm(np.array(self._ik.named.data.site_xpos[self.site]) - target))
        for i, (lo, hi) in LIMITED.items():
            if not lo <= q[i] <= hi:
                raise Unreachable(f"the arm cannot reach {np.round(target, 3).tolist()} pointing down (joint "
                                  f"{i + 1} would leave its range)")
        return q, err

    def plan_path(self, points: np.ndarray, record: bool = True) -> list[tuple[np.ndarray, float]]:
        """IK for each of ``points`` (N x 3), each solved from the one before, the carriage where
        :func:`rail_of` puts it: (joint angles, the carriage's place) a point. Raises :class:`Unreachable`
        before anything moves when one is outside the workspace or unsolved (a path is checked whole first).
        ``record``: the largest IK error counts in ``max_error`` (False: a plan's dry run, never carried out)."""
        qs, seed = [], self.q.copy()
        for p in np.asarray(points, float):
            base = rail_of(p)
            if not in_workspace(p, base):
                raise Unreachable(f"{np.round(p, 3).tolist()} is outside the JACO's workspace (|x| <= "
                                  f"{REACH_X + RAIL_RANGE:g} m with its rail, grip height {REACH_Z[0]} to {REACH_Z[1]} m)")
            q, err = self.solve(p, seed, base)
            if err > 0.004:
                raise Unreachable(f"the arm cannot reach {np.round(p, 3).tolist()} pointing down (IK error "
                                  f"{err * 1000:.0f} mm)")
            if record:
                self.max_error = max(self.max_error, err)
            qs.append((q, base))
            seed = q
        return qs

    # ------------------------------------------------------------ control
    def _control(self) -> None:
        ph = self.world.physics
        e = self.q - np.array(self.joints.qpos)
        bias = np.array(ph.data.qfrc_bias[self._dofs]) / self._kv  # gravity and the rest, fed forward
        self.actuators.ctrl[:] = np.clip(KP * e + bias, -self._vmax, self._vmax)
        self.finger_act.ctrl[:] = self._finger_cmd
        self.rail.ctrl = self.base

    def _step(self, seconds: float) -> None:
        dt = self.world.physics.model.opt.timestep
        for _ in range(max(1, int(round(seconds / dt)))):
            self._control()
            self.world.step(1)
            self._since += dt
            if self.record is not None and self._since >= self.frame_dt - 1e-9:
                self._since = 0.0
                self.record()

    def settle(self, seconds: float) -> None:
        self._step(seconds)

    def tip(self) -> np.ndarray:
        return np.array(self.world.physics.named.data.site_xpos[self.site], float)

    def _drive(self, qs: list[tuple[np.ndarray, float]], seconds: float, wait: bool = True) -> None:
        """Through the waypoints ``qs`` (joint angles, the carriage's place) in at least ``seconds`` (each
        segment as long as the joints' speed limits need, at 80 %, and the rail's), then wait until the arm is
        there."""
        dt = self.world.physics.model.opt.timestep
        per = seconds / max(1, len(qs))
        for q, base in qs:
            start, b0 = self.q.copy(), self.base
            need = max(float(np.max(np.abs(q - start) / (0.8 * self._vmax))), abs(base - b0) / RAIL_SPEED)
            n = max(1, int(round(max(per, need) / dt)))
            for k in range(1, n + 1):
                self.q = start + (q - start) * (k / n)
                self.base = b0 + (base - b0) * (k / n)
                self._step(dt)
        for _ in range(100 if wait else 0):  # the loop lags the command: give it up to 0.2 s more to arrive
            if np.max(np.abs(self.q - np.array(self.joints.qpos))) < 0.004:
                break
            self._step(dt)

    def follow(self, points: np.ndarray, seconds: float, holding: str | None = None) -> None:
        """The grip site through ``points`` (N x 3, pointing down) in ``seconds`` (longer where the joints'
        speeds need it); the whole path is solved, and refused (:class:`Unreachable`), before it moves.
        ``holding``: the block the fingers hold, checked at every waypoint (:class:`Slipped` when it is lost)."""
        qs = self.plan_path(points)
        if holding is None:
            self._drive(qs, seconds)
            return
        offset = self.world.block_pos(holding) - self.tip()
        per = seconds / max(1, len(qs))
        for waypoint in qs:
            self._drive([waypoint], per, wait=False)
            self.check_held(holding, offset)
        self._drive([], 0.0)

    def move_to(self, target: np.ndarray, seconds: float, step: float = 0.01, holding: str | None = None) -> None:
        """A straight line from where the grip site is, a waypoint every ``step`` metres (minimum jerk)."""
        start = self.tip()
        n = max(2, int(np.linalg.norm(np.asarray(target) - start) / step) + 1)
        s = np.linspace(0, 1, n)[1:, None]
        s = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        self.follow(start + (np.asarray(target, float) - start) * s, seconds, holding=holding)

    # ------------------------------------------------------------ a grasp
    def check_held(self, colour: str, offset: np.ndarray) -> None:
        """The grasp check: the fingers touch the block (the physics' contacts: the hand's touch) and it moves
        with the hand (it keeps the offset it had from the grip site, within 8 mm: what the fingers' encoders
        and torques would tell a real JACO). :class:`Slipped` otherwise."""
        if not self.holds(colour):
            raise Slipped(f"the fingers no longer touch the {colour} block ({self.contacts() or 'no contacts'})")
        moved = float(np.linalg.norm(self.world.block_pos(colour) - self.tip() - offset))
        if moved > 0.008:
            raise Slipped(f"the {colour} block slid {moved * 1000:.0f} mm in the fingers")

    def pick(self, colour: str, centre: np.ndarray, lift: float = 0.015) -> None:
        """A top grasp of the block at ``centre`` (where the camera saw it): over it at a safe height, down,
        the fingers closed, lifted by ``lift``; checked (:meth:`check_held`: it rose with the hand, the fingers
        touch it). :class:`Slipped` when it did not come up with the hand."""
        g = grasp_point(centre)
        if self._finger_cmd > 0:
            self.grip(False, 0.5)
        tip = self.tip()
        high = max(SAFE_Z, g[2] + 0.06)
        if tip[2] < high - 0.01:
            self.move_to(np.array([tip[0], tip[1], high]), 0.4)
        self.move_to(np.array([g[0], g[1], high]), 1.0)
        self.move_to(g + np.array([0.0, 0.0, 0.03]), 0.5)
        self.move_to(g, 0.4)
        self.grip(True)
        before = self.world.block_pos(colour) - self.tip()
        if not self.holds(colour):
            raise Slipped(f"the fingers closed without holding the {colour} block ({self.contacts() or 'no contacts'})")
        self.move_to(g + np.array([0.0, 0.0, lift]), 0.4)
        self.settle(0.15)
        self.check_held(colour, before)

    def place(self, centre: np.ndarray, holding: str | None = None) -> None:
        """Set the held block down with its centre at ``centre`` (on the table or a block), open, rise clear."""
        g = grasp_point(centre)
        self.move_to(g + np.array([0.0, 0.0, 0.002]), 0.5, holding=holding)
        self.settle(0.2)
        self.grip(False, 0.5)
        self.move_to(self.tip() + np.array([0.0, 0.0, 0.05]), 0.4)

    def release_and_rise(self) -> None:
        """Open the fingers and rise clear (after a slip: to take the block again)."""
        self.grip(False, 0.5)
        tip = self.tip()
        self.move_to(np.array([tip[0], tip[1], max(SAFE_Z, tip[2])]), 0.5)

    def park(self) -> None:
        """Up clear of every stack and back to the parked pose, out of the camera's view."""
        tip = self.tip()
        if tip[2] < SAFE_Z - 0.01:
            self.move_to(np.array([tip[0], tip[1], SAFE_Z]), 0.5)
        self.move_to(HOME_TIP, 1.0, step=0.02)
        self.settle(0.3)

    # ------------------------------------------------------------ the hand
    def grip(self, close: bool, seconds: float = 1.5) -> None:
        """Close the fingers until they stop (on the block, pressing it; at most ``seconds``) or open them for
        ``seconds``."""
        self._finger_cmd = FINGER_SPEED if close else -FINGER_SPEED
        if not close:
            self._step(seconds)
            return
        self._step(0.3)
        waited = 0.3
        while waited < seconds:
            self._step(0.05)
            waited += 0.05
            if np.max(np.abs(np.array(self.fingers.qvel))) < 0.05:  # every finger stopped: on the block, or shut
                break
        self._step(0.1)

    def finger_angles(self) -> np.ndarray:
        return np.array(self.fingers.qpos, float)

    def contacts(self) -> dict[str, set[int]]:
        """Which fingers (1, 2, 3) touch which block, from the physics' contacts."""
        d, w = self.world.physics.data, self.world
        out: dict[str, set[int]] = {}
        for i in range(d.ncon):
            c = d.contact[i]
            for a, b in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                if a in self._finger_geoms and c.dist < 0.002:
                    colour = w.block_of_geom(b)
                    if colour is not None:
                        out.setdefault(colour, set()).add(self._finger_geoms[a])
        return out

    def holds(self, colour: str) -> bool:
        """The fingers hold the block: the thumb and at least one finger opposite it touch it."""
        touching = self.contacts().get(colour, set())
        return 1 in touching and bool(touching & {2, 3})

    def hand_touches(self) -> set[str]:
        """The blocks any part of the hand touches."""
        d, w = self.world.physics.data, self.world
        out = set()
        for i in range(d.ncon):
            c = d.contact[i]
            for a, b in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                if a in self._hand_geoms and (colour := w.block_of_geom(b)) is not None:
                    out.add(colour)
        return out


def grasp_point(block_centre: np.ndarray) -> np.ndarray:
    """Where the grip site goes to hold a block (its centre, metres)."""
    return np.asarray(block_centre, float) + GRIP


def block_path_to_grip(path: np.ndarray) -> np.ndarray:
    """A held block's path (N x 3, its centre, the table's frame: what the motion stage generates) as the grip
    site's, capped to the workspace: across no farther than the hand reaches, and no higher (a learned arc
    stretched over a long carry is flattened at the ceiling instead of leaving the arm's reach)."""
    p = np.array(path, float)
    p[:, 0] = np.clip(p[:, 0], -REACH_X - RAIL_RANGE, REACH_X + RAIL_RANGE)
    p[:, 2] = np.clip(p[:, 2], BLOCK / 2, REACH_Z[1] - GRIP[2] - 0.005)
    return p + GRIP
