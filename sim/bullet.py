"""pybullet, imported without its banner: the one place the simulator's modules take it from.

``from iqlsim.sim.bullet import pybullet`` loads pybullet on first use only (the package
``iqlsim.sim`` does not), so a command that only reads a configuration never pays for it.
"""

from iqlsim.sim.quiet import import_pybullet_quietly

import_pybullet_quietly()

import pybullet  # noqa: E402  (after the quiet import: its banner is already spent)
from pybullet_utils.bullet_client import BulletClient  # noqa: E402

__all__ = ["BulletClient", "pybullet"]
