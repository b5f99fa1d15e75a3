"""iqlsim: the IQL grid path planner of the paper, its baselines, and a physics check of its claims.

Importing ``iqlsim`` registers the gymnasium envs ``iqlsim/Grid-v0`` (and ``iqlsim/Grid-<world>-v0``
for each bundled world) and ``iqlsim/DiffDrive-v0``, without importing gymnasium: at once if it is
already imported, else as soon as it is (iqlsim.envs).
"""

from iqlsim import envs as _envs  # noqa: F401  (registers the env ids)

__version__ = "0.1.0"
