"""Inverse kinematics of the NAO-style arm: damped least squares on ``mj_jac``, within joint limits.

The task is five-dimensional, as the arm is: the pad's position (3) and its face
(on the palm) pointing straight down (2), so the magnet meets a block's top face flat. IK runs on
its own ``MjData`` so that solving never disturbs the simulation.
"""

from __future__ import annotations

import mujoco
import numpy as np


class ArmIK:
    def __init__(self, model: mujoco.MjModel, joint_ids: list[int], tip_site: int, hand_body: int,
                 orientation_weight: float = 0.3, damping: float = 0.02, rail_id: int | None = None):
        self.model = model
        self.data = mujoco.MjData(model)
        self.rail = None if rail_id is None else int(model.jnt_qposadr[rail_id])  # the torso's slide, set, not solved
        self.qadr = np.array([model.jnt_qposadr[j] for j in joint_ids])
        self.dadr = np.array([model.jnt_dofadr[j] for j in joint_ids])
        self.lo = np.array([model.jnt_range[j][0] for j in joint_ids])
        self.hi = np.array([model.jnt_range[j][1] for j in joint_ids])
        self.site = tip_site
        self.body = hand_body
        self.w = orientation_weight
        self.lam = damping
        self._jp = np.zeros((3, model.nv))
        self._jr = np.zeros((3, model.nv))

    def forward(self, q: np.ndarray, base: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Tip position and pad normal (the palm's outward normal, the hand's -z) at joint angles ``q``
        (``base``: the torso's place on its rail)."""
        self.data.qpos[self.qadr] = q
        if self.rail is not None:
            self.data.qpos[self.rail] = base
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site].copy(), -self.data.xmat[self.body].reshape(3, 3)[:, 2].copy()

    def heading(self, q: np.ndarray, base: float = 0.0) -> float:
        """The hand's heading about the vertical at joint angles ``q`` (degrees: its long axis in the table's
        plane, from the table's x axis); with the pad down, a block on the pad turns with it."""
        self.forward(q, base)
        axis = self.data.xmat[self.body].reshape(3, 3)[:, 1]
        return float(np.degrees(np.arctan2(axis[1], axis[0])))

    def solve(self, target: np.ndarray, q0: np.ndarray, down: bool = True, iters: int = 200,
              tol: float = 5e-4, base: float = 0.0) -> tuple[np.ndarray, float]:
        """Joint angles putting the tip at ``target`` (pad down) with the torso at ``base`` on its rail;
        returns (q, position error)."""
        q = np.clip(np.asarray(q0, float).copy(), self.lo, self.hi)
        want = np.array([0.0, 0.0, -1.0])
        err = np.inf
        for _ in range(iters):
            pos, normal = self.forward(q, base)
            ep = target - pos
            eo = np.cross(normal, want) if down else np.zeros(3)
            err = float(np.linalg.norm(ep))
            if err < tol and (not down or normal @ want > 0.995):
                break
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_jac(self.model, self.data, self._jp, self._jr, self.data.site_xpos[self.site], self.body)
            jac = np.vstack([self._jp[:, self.dadr], self.w * self._jr[:, self.dadr]])
            e = np.concatenate([ep, self.w * eo])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + self.lam ** 2 * np.eye(6), e)
            step = np.linalg.norm(dq)
            if step > 0.3:
                dq *= 0.3 / step
            q = np.clip(q + dq, self.lo, self.hi)
        pos, _ = self.forward(q, base)
        return q, float(np.linalg.norm(target - pos))
