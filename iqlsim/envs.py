"""Every gymnasium env id of the project, registered in this one place (imported by ``iqlsim``)."""

from __future__ import annotations

import gymnasium

GRID_ENV_ID = "iqlsim/Grid-v0"
DIFFDRIVE_ENV_ID = "iqlsim/DiffDrive-v0"


def make_grid(**kwargs):
    """``Grid-v0``: a :class:`planner.grid_env.GridEnv`. Registered as this function rather than
    the class so that ``gymnasium.make(..., render_mode="human")`` reaches the env, which refuses
    it with a message naming what to use: given the class, gymnasium would see its render modes and
    wrap it in ``HumanRendering`` instead, which needs pygame and fails only at the first reset."""
    from iqlsim.planner.grid_env import GridEnv

    return GridEnv(**kwargs)


def make_diffdrive(world=None, waypoints_m=None, plan=None, config=None, robot=None, **kwargs):
    """``DiffDrive-v0``: a :class:`sim.diffdrive_env.DiffDriveEnv`. Given a world but no path
    (``waypoints_m`` or ``plan``), the exact shortest path for the robot, planned in its
    configuration space, so that the robot does not drive a straight line through the walls."""
    from iqlsim.sim.diffdrive_env import DiffDriveEnv

    if world is not None and waypoints_m is None and plan is None:
        from iqlsim.planner.config import PlannerConfig
        from iqlsim.planner.plan import plan as make_plan
        from iqlsim.sim.fit import robot_world
        from iqlsim.sim.robots import resolve_robot
        from iqlsim.worlds import resolve_world

        loaded = resolve_world(world) if isinstance(world, str) else world
        robot_config = config if config is not None else resolve_robot(robot or "default").config()
        plan = make_plan(robot_world(loaded, robot_config.validate()), "shortest", 0, PlannerConfig())
        world = loaded
    return DiffDriveEnv(world=world, waypoints_m=waypoints_m, plan=plan, config=config, robot=robot, **kwargs)


def register_envs() -> None:
    registered = gymnasium.registry
    if GRID_ENV_ID not in registered:
        gymnasium.register(
            id=GRID_ENV_ID,
            entry_point="iqlsim.envs:make_grid",
            # None: the env truncates itself after the learners' episode budget on its world.
            max_episode_steps=None,
        )
    if DIFFDRIVE_ENV_ID not in registered:
        gymnasium.register(
            id=DIFFDRIVE_ENV_ID,
            entry_point="iqlsim.envs:make_diffdrive",
            # None: the env truncates itself at its time limit, which grows with the plan's length.
            max_episode_steps=None,
        )


register_envs()
