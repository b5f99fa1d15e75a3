"""The differential-drive robot in pybullet: the URDF template filled from SimConfig, loaded,
driven by wheel torques and read back. Every call names its client.
"""

from __future__ import annotations

import math
from importlib import resources
from typing import NamedTuple

from iqlsim.sim.bullet import pybullet
from iqlsim.sim.config import SimConfig
from iqlsim.sim.scene import ALL_GROUPS, FLOOR_GROUP, ROBOT_GROUP, WHEEL_GROUP, urdf_file, visual_flags

LEFT, RIGHT = 0, 1


def urdf_text(config: SimConfig) -> str:
    """The robot's URDF with sizes, masses and inertias from ``config`` (solid-body inertias)."""
    template = resources.files("iqlsim.sim").joinpath("assets/diffdrive.urdf").read_text(encoding="utf-8")
    h, m = config.chassis_height_m, config.chassis_mass_kg
    wr, ww, wm = config.wheel_radius_m, config.wheel_width_m, config.wheel_mass_kg
    # Chassis bottom sits ground_clearance above the floor; the base origin is at axle height.
    chassis_z = -wr + config.ground_clearance_m + h / 2
    if config.chassis_shape == "box":
        length, width = config.chassis_length_m, config.chassis_width_m
        geometry = f'<box size="{length!r} {width!r} {h!r}"/>'
        # A solid box: I_xx = m (w^2 + h^2) / 12, and so on.
        ixx, iyy, izz = (
            m * (width**2 + h * h) / 12,
            m * (length**2 + h * h) / 12,
            m * (length**2 + width**2) / 12,
        )
        front, marker = length / 2, 0.3 * min(length, width) / 2
    else:
        r = config.chassis_radius_m
        geometry = f'<cylinder radius="{r!r}" length="{h!r}"/>'
        ixx = iyy = m * (3 * r * r + h * h) / 12
        izz = m * r * r / 2
        front, marker = r, 0.3 * r
    values = {
        "com_x": -config.chassis_com_back_m,
        "chassis_z": chassis_z,
        "chassis_mass": m,
        "chassis_ixx": ixx,
        "chassis_iyy": iyy,
        "chassis_izz": izz,
        "marker_x": front - marker,
        "marker_z": chassis_z + h / 2 + 0.002,
        "marker_size": marker,
        "wheel_mass": wm,
        # A wheel is a solid disc turning about y: I_yy = m r^2 / 2, I_xx = I_zz = m (3 r^2 + w^2) / 12.
        # About the axle the wheel also carries the geared motor's rotor (MuJoCo's "armature"):
        # without it a 50 g wheel that loses grip spins up in milliseconds. Bullet rejects a
        # tensor that breaks the triangle inequality, so it is added as a disc (J/2 across).
        "wheel_iyy": wm * wr * wr / 2 + config.wheel_drive_inertia_kgm2,
        "wheel_ixx": wm * (3 * wr * wr + ww * ww) / 12 + config.wheel_drive_inertia_kgm2 / 2,
        "wheel_radius": wr,
        "wheel_width": ww,
        "half_track": config.track_width_m / 2,
        "caster_mass": config.caster_mass_kg,
        "caster_i": 0.4 * config.caster_mass_kg * config.caster_radius_m**2,
        "caster_radius": config.caster_radius_m,
        "caster_back": config.caster_back_m,
        # The caster ball touches the floor: its centre is caster_radius above it.
        "caster_z": -wr + config.caster_radius_m,
    }
    numbers = {key: repr(float(value)) for key, value in values.items()}
    return template.format(chassis_geometry=geometry, **numbers)


class RobotState(NamedTuple):
    """What the robot's sensors would report, measured from the physics (world frame, SI); a
    named tuple, not a frozen dataclass: one is made at every control step, in a fifth of the time."""

    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float
    omega_radps: float
    wheel_left_radps: float
    wheel_right_radps: float


class Robot:
    """The loaded robot: its body id, wheel joints, and torque control with the motors disabled
    (its visual shapes left out when ``visual_shapes`` is False: the physics never reads them)."""

    def __init__(
        self, client, config: SimConfig, x_m: float, y_m: float, yaw_rad: float, visual_shapes: bool = True
    ):
        self.client = client
        self.config = config
        with urdf_file(urdf_text(config), "iqlsim-diffdrive-") as path:
            # Without URDF_USE_INERTIA_FROM_FILE pybullet recomputes inertias from the collision
            # shapes and ignores the URDF's (a wheel then gets the inertia of a speck).
            self.body = client.loadURDF(
                path,
                basePosition=[x_m, y_m, config.wheel_radius_m],
                baseOrientation=client.getQuaternionFromEuler([0.0, 0.0, yaw_rad]),
                flags=pybullet.URDF_USE_INERTIA_FROM_FILE | visual_flags(visual_shapes),
            )
        # pybullet's "base position" is the base's centre of mass, not the URDF link origin (the
        # axle midpoint); keep the offset to convert, since the chassis mass sits behind the axle.
        self._com_offset = client.getDynamicsInfo(self.body, -1)[3]
        self._com_to_origin = client.invertTransform(self._com_offset, [0.0, 0.0, 0.0, 1.0])
        names = {
            client.getJointInfo(self.body, j)[1].decode(): j for j in range(client.getNumJoints(self.body))
        }
        self.wheel_joints = [names["wheel_left_joint"], names["wheel_right_joint"]]
        caster_link = names["caster_joint"]
        for link in (-1, *range(client.getNumJoints(self.body))):
            # Bullet's default link damping (0.04) is a made-up drag that would show up as
            # torque; the only losses here are the caster's friction and the contacts.
            client.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0)
        for joint in self.wheel_joints:
            client.changeDynamics(self.body, joint, lateralFriction=config.wheel_friction)
            client.setCollisionFilterGroupMask(self.body, joint, WHEEL_GROUP, FLOOR_GROUP)
        for link in (-1, caster_link):
            client.setCollisionFilterGroupMask(self.body, link, ROBOT_GROUP, ALL_GROUPS)
        client.changeDynamics(
            self.body,
            caster_link,
            lateralFriction=config.caster_friction,
            rollingFriction=0.0,
            spinningFriction=0.0,
        )
        # The default velocity motors would hold the wheels; with force 0 they are off, so the
        # torques given to TORQUE_CONTROL are the only ones the wheels receive.
        client.setJointMotorControlArray(
            self.body,
            self.wheel_joints,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=[0.0, 0.0],
            forces=[0.0, 0.0],
        )
        # Called at every physics or control step: pybullet's own functions with the client's id,
        # positional where they take it (BulletClient builds a partial at every attribute look-up
        # and merges keywords at every call). multiplyTransforms and getEulerFromQuaternion are
        # pure arithmetic and need no client.
        self.client_id = client._client
        self._com_to_origin_position, self._com_to_origin_orientation = self._com_to_origin

    def apply_torques(self, left_nm: float, right_nm: float) -> None:
        """Torque for the next physics step only: pybullet clears TORQUE_CONTROL after each step."""
        pybullet.setJointMotorControlArray(
            self.body,
            self.wheel_joints,
            pybullet.TORQUE_CONTROL,
            forces=[left_nm, right_nm],
            physicsClientId=self.client_id,
        )

    def place(self, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Put the robot at a pose, at rest (for rendering a recorded trace, not for physics)."""
        orientation = self.client.getQuaternionFromEuler([0.0, 0.0, yaw_rad])
        com, _ = self.client.multiplyTransforms(
            [x_m, y_m, self.config.wheel_radius_m], orientation, self._com_offset, [0.0, 0.0, 0.0, 1.0]
        )
        self.client.resetBasePositionAndOrientation(self.body, com, orientation)

    def state(self) -> RobotState:
        body, client_id = self.body, self.client_id
        com, orientation = pybullet.getBasePositionAndOrientation(body, client_id)
        position, _ = pybullet.multiplyTransforms(
            com, orientation, self._com_to_origin_position, self._com_to_origin_orientation
        )
        (vx, vy, _), (wx, wy, wz) = pybullet.getBaseVelocity(body, client_id)
        yaw = pybullet.getEulerFromQuaternion(orientation)[2]
        # The axle midpoint's velocity: the centre of mass's plus omega x arm (written out: at
        # every control step np.cross costs more than the rest of the read-back).
        ax, ay, az = position[0] - com[0], position[1] - com[1], position[2] - com[2]
        vx += wy * az - wz * ay
        vy += wz * ax - wx * az
        left, right = pybullet.getJointStates(body, self.wheel_joints, client_id)
        return RobotState(
            position[0],
            position[1],
            yaw,
            vx * math.cos(yaw) + vy * math.sin(yaw),
            wz,
            left[1],
            right[1],
        )
