"""The foundation under ``worlds/``, ``planner/`` and ``sim/`` (imported as ``iqlsim.core``):
declared value ranges (``bounds``), worker pools that survive a dead worker (``workers``) and
how a user's value is quoted in a message (``text``). It imports no other part of iqlsim."""
