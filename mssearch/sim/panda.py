"""The Franka Panda from pybullet_data: inverse kinematics, joint motion in physics or kinematic, gripper.

Frames: world, z up. The tool point is link 11 ``panda_grasptarget`` (between the pads). A top-down hand has
orientation ``euler(pi, 0, yaw)``; its fingers close along the world direction at angle ``yaw - pi/2``
(the inverse of :func:`hand_yaw_for_axis`). Inverse kinematics runs in a second DIRECT client with its own
Panda, so that the world is never disturbed by IK queries.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mssearch.sim.client import Physics
from mssearch.sim.gripper import FINGER_OPEN

ARM_JOINTS = list(range(7))
FINGER_JOINTS = [9, 10]
TOOL_LINK = 11
HAND_LINKS = [8, 9, 10, 11]
HOME_JOINTS = [0.0, -0.6, 0.0, -2.4, 0.0, 1.8, math.pi / 4]
URDF = "franka_panda/panda.urdf"


def top_down(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (xyzw) of a hand pointing down with rotation ``yaw`` (rad) about the world z axis."""
    cr, sr = math.cos(math.pi / 2), math.sin(math.pi / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    # euler (pi, 0, yaw) as PyBullet composes it: Rz(yaw) * Rx(pi).
    return (sr * cy, sr * sy, cr * sy, cr * cy)


def quaternion_product(first: Sequence[float], second: Sequence[float]) -> tuple[float, float, float, float]:
    """The Hamilton product of two quaternions (xyzw): the rotation ``second`` then ``first``. (Four lines;
    PyBullet's ``multiplyTransforms`` needs a client, and scipy is not a dependency.)"""
    x1, y1, z1, w1 = first
    x2, y2, z2, w2 = second
    return (
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    )


def tilt_rotation(axis_angle: float, about: float, across: float) -> tuple[float, float, float, float]:
    """The world-frame rotation (xyzw) that tilts a top-down hand whose fingers close along world angle
    ``axis_angle``: by ``about`` (rad) about the closing axis (the fingers stay level, the hand leans sideways),
    then by ``across`` (rad) about the horizontal axis across it (the hand leans along the closing direction)."""
    c, s = math.cos(axis_angle), math.sin(axis_angle)
    half_about, half_across = about / 2.0, across / 2.0
    about_q = (c * math.sin(half_about), s * math.sin(half_about), 0.0, math.cos(half_about))
    across_q = (-s * math.sin(half_across), c * math.sin(half_across), 0.0, math.cos(half_across))
    return quaternion_product(across_q, about_q)


def rotate_vector(quaternion: Sequence[float], vector: Sequence[float]) -> np.ndarray:
    """``vector`` rotated by ``quaternion`` (xyzw)."""
    x, y, z, w = quaternion
    u = np.array([x, y, z])
    v = np.asarray(vector, dtype=float)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def hand_yaw_for_axis(axis_angle: float) -> float:
    """The top-down hand yaw whose fingers close along world angle ``axis_angle`` (rad)."""
    return axis_angle + math.pi / 2


def wrap_angle(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class Panda:
    """The robot in the world client, plus an IK twin in its own client."""

    def __init__(self, physics: Physics, twin: Physics, base_position: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        self.physics = physics
        p = physics.p
        self.body = p.loadURDF(URDF, list(base_position), useFixedBase=True)
        info = [p.getJointInfo(self.body, j) for j in range(p.getNumJoints(self.body))]
        self.lower = np.array([info[j][8] for j in ARM_JOINTS])
        self.upper = np.array([info[j][9] for j in ARM_JOINTS])
        self.max_force = np.array([info[j][10] for j in ARM_JOINTS])
        self.max_velocity = np.array([info[j][11] for j in ARM_JOINTS])
        # The twin client is the world's, reused across episodes; it holds nothing but this Panda.
        self.twin = twin
        twin.reset()
        self.twin_body = twin.p.loadURDF(URDF, list(base_position), useFixedBase=True)
        self.set_joints(HOME_JOINTS)
        self.set_fingers(FINGER_OPEN)

    # ----------------------------------------------------------------- state
    def joints(self) -> np.ndarray:
        return np.array([s[0] for s in self.physics.p.getJointStates(self.body, ARM_JOINTS)])

    def finger_opening(self) -> float:
        """Sum of both finger joints (m); the pad gap is about this minus the pads' thickness."""
        return float(sum(s[0] for s in self.physics.p.getJointStates(self.body, FINGER_JOINTS)))

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        state = self.physics.p.getLinkState(self.body, TOOL_LINK, computeForwardKinematics=True)
        return np.array(state[4]), np.array(state[5])

    def set_joints(self, joints: Sequence[float]) -> None:
        """Move the arm kinematically (no physics) and make the motors hold the new pose."""
        p = self.physics.p
        for joint, value in zip(ARM_JOINTS, joints):
            p.resetJointState(self.body, joint, float(value), 0.0)
        self.command_joints(joints)

    def set_fingers(self, each: float) -> None:
        """Place both fingers kinematically at ``each`` metres from the centre and hold them there."""
        p = self.physics.p
        for joint in FINGER_JOINTS:
            p.resetJointState(self.body, joint, each, 0.0)
        self.command_fingers(each)

    def command_joints(self, joints: Sequence[float]) -> None:
        """Position-control targets for the arm, with the URDF's efforts and velocity limits."""
        p = self.physics.p
        for joint, value in zip(ARM_JOINTS, joints):
            p.setJointMotorControl2(
                self.body,
                joint,
                p.POSITION_CONTROL,
                targetPosition=float(value),
                force=float(self.max_force[joint]),
                maxVelocity=float(self.max_velocity[joint]),
            )

    def command_fingers(self, each: float, force: float = 20.0) -> None:
        p = self.physics.p
        for joint in FINGER_JOINTS:
            p.setJointMotorControl2(
                self.body, joint, p.POSITION_CONTROL, targetPosition=each, force=force, maxVelocity=0.2
            )

    # ----------------------------------------------------------------- kinematics
    def inverse_kinematics(
        self, position: Sequence[float], orientation: Sequence[float], seed: Sequence[float] | None = None
    ) -> tuple[np.ndarray, float]:
        """Joint angles that put the tool at ``position`` (m) / ``orientation`` (xyzw), and the residual (m).

        Null-space IK (rest pose = ``seed``) first, then plain IK refined from that answer up to 4 times: the
        null-space solution alone is off by millimetres to centimetres.
        """
        seed = np.asarray(HOME_JOINTS if seed is None else seed, dtype=float)
        self._set_twin(seed)
        solution = self._solve(
            position,
            orientation,
            lowerLimits=self.lower.tolist(),
            upperLimits=self.upper.tolist(),
            jointRanges=(self.upper - self.lower).tolist(),
            restPoses=seed.tolist(),
        )
        error = math.inf
        for _ in range(5):
            solution = np.clip(solution, self.lower, self.upper)
            self._set_twin(solution)
            reached = np.array(self.twin.p.getLinkState(self.twin_body, TOOL_LINK, computeForwardKinematics=True)[4])
            error = float(np.linalg.norm(reached - np.asarray(position)))
            if error < 1e-4:
                break
            solution = self._solve(position, orientation)
        return solution, error

    def _solve(self, position: Sequence[float], orientation: Sequence[float], **null_space: list[float]) -> np.ndarray:
        """One call of PyBullet's IK on the twin from its current joints; ``null_space``: the limits, ranges and
        rest poses of its null-space variant."""
        return np.array(
            self.twin.p.calculateInverseKinematics(
                self.twin_body,
                TOOL_LINK,
                list(position),
                list(orientation),
                maxNumIterations=100,
                residualThreshold=1e-5,
                **null_space,
            )[:7]
        )

    def _set_twin(self, joints: Sequence[float]) -> None:
        for joint, value in zip(ARM_JOINTS, joints):
            self.twin.p.resetJointState(self.twin_body, joint, float(value))

    def forward_kinematics(self, joints: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (m) and orientation (xyzw) for ``joints``, computed on the twin."""
        self._set_twin(joints)
        state = self.twin.p.getLinkState(self.twin_body, TOOL_LINK, computeForwardKinematics=True)
        return np.array(state[4]), np.array(state[5])
