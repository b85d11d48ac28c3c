"""The NAO-style arm's model, shared by the simulator and the hardware bridge: joints, ranges, links,
forward kinematics and damped-least-squares IK in plain numpy.

One description: the simulator builds its MJCF arm from these numbers (and solves IK on
MuJoCo's ``mj_jac``), the hardware stub solves IK here; a test checks that the two agree.
Frame: table top z = 0, x across the table, y away from the robot, z up (metres). The
robot faces +y; NAO's frame (x forward, y left, z up) maps to world (+y, -x, +z).
"""

from __future__ import annotations

import numpy as np

# NAO's left arm (Aldebaran documentation): joint ranges in rad, link lengths in m.
NAO_JOINTS = [
    ("shoulder_pitch", (-2.0857, 2.0857)),
    ("shoulder_roll", (-0.3142, 1.3265)),
    ("elbow_yaw", (-2.0857, 2.0857)),
    ("elbow_roll", (-1.5446, -0.0349)),
    ("wrist_yaw", (-1.8238, 1.8238)),
]
NAO_UPPER_ARM = 0.105
NAO_LOWER_ARM = 0.05595
NAO_HAND = 0.05775
SCALE = 2.3  # NAO reaches ~0.22 m; scaled, every place on the table is in reach
SHOULDER = (0.0, -0.36, 0.20)
# the magnet's tip, in the hand's frame: near the end of the hand, under the palm
TIP = (0.0, NAO_HAND * SCALE - 0.02, -0.02)

# named poses (joint angles, rad), shared by the simulator and the hardware bridge
HOME = np.array([1.5, 0.2, 0.0, -1.2, 0.0])  # hanging down in front of the table, out of the camera's view
READY = np.array([0.056, 0.729, -0.042, -1.457, 0.042])  # tip at (0, 0, 0.17), pad down: above the table's centre
FRONT = np.array([-0.083, -0.049, 0.014, -1.356, -0.085])  # tip at (0.25, -0.08, 0.2): high, in front of every block

FWD, LEFT, UP = np.array([0.0, 1.0, 0.0]), np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
AXES = [LEFT, UP, FWD, UP, FWD]  # joint axes in the zero pose
LO = np.array([r[0] for _, r in NAO_JOINTS])
HI = np.array([r[1] for _, r in NAO_JOINTS])


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1 - c
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def forward(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Tip position, hand rotation, and each joint's (position, world axis)."""
    up, low = NAO_UPPER_ARM * SCALE, NAO_LOWER_ARM * SCALE
    offsets = [np.zeros(3), np.zeros(3), up * FWD, np.zeros(3), low * FWD]  # joint i's origin in link i-1
    pos = np.array(SHOULDER, float)
    rot = np.eye(3)
    joints = []
    for i in range(5):
        pos = pos + rot @ offsets[i]
        axis = rot @ AXES[i]
        joints.append((pos.copy(), axis))
        rot = rot @ _rot(AXES[i], q[i])
    tip = pos + rot @ np.array(TIP)
    return tip, rot, joints


def pad_normal(rot: np.ndarray) -> np.ndarray:
    return -rot[:, 2]


def solve(target: np.ndarray, q0: np.ndarray, iters: int = 200, tol: float = 5e-4, w: float = 0.3,
          lam: float = 0.02) -> tuple[np.ndarray, float]:
    """Joint angles putting the tip at ``target`` with the magnet pad facing down; (q, position error)."""
    q = np.clip(np.asarray(q0, float).copy(), LO, HI)
    want = np.array([0.0, 0.0, -1.0])
    for _ in range(iters):
        tip, rot, joints = forward(q)
        ep = np.asarray(target) - tip
        n = pad_normal(rot)
        eo = np.cross(n, want)
        if np.linalg.norm(ep) < tol and n @ want > 0.995:
            break
        jp = np.stack([np.cross(a, tip - p) for p, a in joints], axis=1)
        jr = np.stack([a for _, a in joints], axis=1)
        jac = np.vstack([jp, w * jr])
        e = np.concatenate([ep, w * eo])
        dq = jac.T @ np.linalg.solve(jac @ jac.T + lam ** 2 * np.eye(6), e)
        step = np.linalg.norm(dq)
        if step > 0.3:
            dq *= 0.3 / step
        q = np.clip(q + dq, LO, HI)
    tip, _, _ = forward(q)
    return q, float(np.linalg.norm(np.asarray(target) - tip))
