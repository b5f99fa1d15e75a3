"""One control step of physics: apply wheel torques, step pybullet, measure what happened.

This is the one stepping code path: :class:`sim.diffdrive_env.DiffDriveEnv` calls it, and the
simulator (:func:`sim.runner.simulate`) runs that env, so a policy trained on the env and the
physics check see the same robot.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from iqlsim.sim.bullet import pybullet
from iqlsim.sim.config import SimConfig
from iqlsim.sim.robot import Robot, RobotState
from iqlsim.sim.scene import MovingHit, Scene, build_scene, lease_client, release_client
from iqlsim.worlds import World

#: How far from every moving body the chassis must be for its velocity to count as the one it
#: meets a body with (sim.scene.MovingBodies.hit): pybullet's solver acts from a few
#: millimetres apart; 5 cm is a few control steps at the robots' speeds.
FREE_GAP_M = 0.05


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
    #: The same two for the world's moving and unknown bodies (sim.scene.MovingBodies), apart
    #: from the walls: inf and False in a world without them.
    clearance_moving_m: float = math.inf
    in_contact_moving: bool = False
    #: The first contact with a moving body within the control step (its time, which body, who
    #: moved into whom), or None.
    moving_hit: MovingHit | None = None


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
        self._free_velocity = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # at rest at the start
        if self.scene.moving is not None:
            # The bodies stand at their t = 0 poses (build_scene placed them) before any step.
            hit = self.scene.moving.hit(self.robot.body, self._chassis_contacts(), 0.0)
            return self._measure(0.0, 0.0, self.scene.touching_obstacle(self.robot.body), hit)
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
        if self.scene.moving is not None:
            return self._step_with_moving(left, right)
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

    def _step_with_moving(self, left: float, right: float) -> Measurement:
        """:meth:`step` in a world with moving bodies: before each physics step every body is
        placed where it is at that step's end (the sim clock: physics step n ends at
        ``n / physics_hz``), and after it the chassis' contacts with them are looked at too,
        apart from the static ones."""
        robot, scene, moving = self.robot, self.scene, self.scene.moving
        client_id, body, joints = robot.client_id, robot.body, robot.wheel_joints
        contacts, hz = self._chassis_contacts, self.config.physics_hz
        decimation = self.config.control_decimation
        forces = [left, right]
        touched, hit = False, None
        first = self._steps * decimation
        for i in range(1, decimation + 1):
            t_s = (first + i) / hz
            moving.place(t_s)
            pybullet.setJointMotorControlArray(
                body, joints, pybullet.TORQUE_CONTROL, forces=forces, physicsClientId=client_id
            )
            pybullet.stepSimulation(client_id)
            points = contacts()
            if points:
                if not touched:
                    touched = scene.touching_obstacle(body)
                if hit is None:
                    hit = moving.hit(body, points, t_s, self._free_velocity)
        self._steps += 1
        return self._measure(left, right, touched, hit)

    def _measure(
        self, left: float, right: float, in_contact: bool, hit: MovingHit | None = None
    ) -> Measurement:
        state = self.robot.state()
        clearance = self.scene.clearance_m(self.robot.body, state.x_m, state.y_m, self._reach_m)
        moving = self.scene.moving
        if moving is not None:
            time_s = self._steps * self.config.control_dt_s
            clearance_moving, points = moving.closest(self.robot.body)
            if clearance_moving > FREE_GAP_M:
                # How the chassis moves while clear of every body: the fault of a collision is
                # read from it, since near a body pybullet's solver already holds the chassis
                # back (a massless body has no velocity to push it with), and the velocity at
                # the meeting would be the body's own.
                self._free_velocity = pybullet.getBaseVelocity(
                    self.robot.body, physicsClientId=self.robot.client_id
                )
            if hit is None and clearance_moving <= 0.0:  # overlapping without a contact point
                hit = moving.hit(self.robot.body, points, time_s, self._free_velocity)
            return Measurement(
                time_s,
                state,
                left,
                right,
                clearance,
                in_contact or clearance <= 0.0,
                clearance_moving,
                hit is not None,
                hit,
            )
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
