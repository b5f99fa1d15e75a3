"""What the robot actually did: pybullet physics following a plan's waypoints."""

from iqlsim.sim.quiet import import_pybullet_quietly

import_pybullet_quietly()
