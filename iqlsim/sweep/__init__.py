"""Sweeps: many maps, problems, planners, protocols, seeds and robots, run on a process pool or
a Dask cluster into a run store that loses nothing (docs/sweeps.md).

* :mod:`iqlsim.sweep.sweep_file`: the sweep file, read and checked;
* :mod:`iqlsim.sweep.spec`: the runs it expands to (:class:`RunTask`);
* :mod:`iqlsim.sweep.task`: one run, plan and physics, as a pure function of its task;
* :mod:`iqlsim.sweep.store`: the SQLite run store, one committed row per finished run;
* :mod:`iqlsim.sweep.engine`: where the runs go (this process, a process pool, Dask);
* :mod:`iqlsim.sweep.summary`: what a benchmark user reads off the store.
"""
