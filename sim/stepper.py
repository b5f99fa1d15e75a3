"""One control step of physics: apply wheel torques, step pybullet, measure what happened.

This is the one stepping code path: :class:`sim.diffdrive_env.DiffDriveEnv` calls it, and the
simulator (:func:`sim.runner.simulate`) runs that env, so a policy trained on the env and the
physics check see the same robot.
"""

from __future__ import annotations

from typing import NamedTuple

from iqlsim.sim.bullet import pybullet
from iqlsim.sim.config import SimConfig
from iqlsim.sim.robot import Robot, RobotState
from iqlsim.sim.scene import Scene, build_scene, lease_client, release_client
from iqlsim.worlds import World


class Measurement(NamedTuple):
    """The state after a control step, and what the physics saw during it (a named tuple: one
    is made at every control step)."""

    time_s: float
    state: RobotState
    #: Torques the motors applied through the step (after saturation at the motor limit).
    torque_left_nm: float
    torque_right_nm: float
    #: Distance from the robot's geometry to the nearest obstacle or wall at the end of the step.
    clearance_m: float
    #: Whether the robot touched an obstacle or wall at any physics step within the control step.
    in_contact: bool


class Stepper:
    """A world and a robot in a physics client of their own."""

    def __init__(self, world: World, config: SimConfig):
        self.world = world
        self.config = config
        self.client = lease_client()
        self.scene: Scene | None = None
        self.robot: Robot | None = None
        self._steps = 0
        # The chassis contains the base point and everything else (wheels, caster) lies within
        # it (SimConfig.validate checks that), so this bounds the robot's reach from it.
        self._reach_m = config.footprint_radius_m + 1e-6

    def reset(self, x_m: float, y_m: float, yaw_rad: float) -> Measurement:
        """Rebuild the scene from scratch (so every run starts from the same solver state)."""
        # No camera looks at this client (pictures are rendered from a scene of their own,
        # sim.render), so the bodies are loaded without their visual shapes.
        self.scene = build_scene(self.client, self.world, self.config, visual_shapes=False)
        self.robot = Robot(self.client, self.config, x_m, y_m, yaw_rad, visual_shapes=False)
        self._chassis_contacts = self.scene.chassis_contacts(self.robot.body)
        self._steps = 0
        return self._measure(0.0, 0.0, in_contact=self.scene.touching_obstacle(self.robot.body))

    def step(self, torque_left_nm: float, torque_right_nm: float) -> Measurement:
        """Hold the torques (saturated at the motor limit) for one control step of physics."""
        assert self.scene is not None and self.robot is not None, "reset() first"
        limit = self.config.motor_torque_limit_nm
        # kinematics.clip, written out (the same operations).
        left = min(max(float(torque_left_nm), -limit), limit)
        right = min(max(float(torque_right_nm), -limit), limit)
        touched = False
        # Run 240 times a simulated second: pybullet's own calls with the client's id (as
        # Robot.apply_torques makes its own), looked up once.
        set_motors, step_simulation, torque_control = (
            pybullet.setJointMotorControlArray,
            pybullet.stepSimulation,
            pybullet.TORQUE_CONTROL,
        )
        robot = self.robot
        client_id, body, joints = robot.client_id, robot.body, robot.wheel_joints
        contacts = self._chassis_contacts
        forces = [left, right]
        for _ in range(self.config.control_decimation):
            # Torque for this physics step only: pybullet clears TORQUE_CONTROL after each step.
            set_motors(body, joints, torque_control, forces=forces, physicsClientId=client_id)
            step_simulation(client_id)
            # Checked at every physics step, so that a brief touch between two control steps
            # is counted rather than hidden; the chassis has no contact at all nearly always,
            # and only a step that leaves one is looked at more closely.
            if not touched and contacts():
                touched = self.scene.touching_obstacle(body)
        self._steps += 1
        return self._measure(left, right, in_contact=touched)

    def _measure(self, left: float, right: float, in_contact: bool) -> Measurement:
        state = self.robot.state()
        clearance = self.scene.clearance_m(self.robot.body, state.x_m, state.y_m, self._reach_m)
        return Measurement(
            self._steps * self.config.control_dt_s,
            state,
            left,
            right,
            clearance,
            in_contact or clearance <= 0.0,
        )

    def close(self) -> None:
        if self.client is not None:
            client, self.client = self.client, None
            release_client(client)
