"""Every gymnasium env id of the project, registered in this one place (imported by ``iqlsim``)."""

from __future__ import annotations

import gymnasium

GRID_ENV_ID = "iqlsim/Grid-v0"
DIFFDRIVE_ENV_ID = "iqlsim/DiffDrive-v0"


def register_envs() -> None:
    registered = gymnasium.registry
    if GRID_ENV_ID not in registered:
        gymnasium.register(
            id=GRID_ENV_ID,
            entry_point="planner.grid_env:GridEnv",
            # None: the env truncates itself after the learners' episode budget on its world.
            max_episode_steps=None,
        )
    if DIFFDRIVE_ENV_ID not in registered:
        gymnasium.register(
            id=DIFFDRIVE_ENV_ID,
            entry_point="sim.diffdrive_env:DiffDriveEnv",
            # None: the env truncates itself at its time limit, which grows with the plan's length.
            max_episode_steps=None,
        )


register_envs()
