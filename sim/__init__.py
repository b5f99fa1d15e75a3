"""What the robot actually did: pybullet physics following a plan's waypoints.

pybullet is imported by the modules that use it (scene, robot, render), from
:mod:`iqlsim.sim.bullet`, so that its banner never prints and a command that only reads a
configuration (``iqlsim --help``) never loads it.
"""
