"""Every gymnasium env id of the project, registered in this one place (imported by ``iqlsim``).

``import iqlsim`` imports this module, which never imports gymnasium itself: gymnasium takes
0.2-0.3 s to import, more than all the rest of ``import iqlsim``, and the command line needs
none of it. Instead the ids are registered at once if gymnasium is already imported, and
otherwise right after its own import, whenever that happens (:class:`_RegisterAfterGymnasium`,
a post-import hook of the kind ``wrapt.register_post_import_hook`` installs). So after
``import iqlsim``, ``gymnasium.make("iqlsim/Grid-v0")`` works whichever of the two was
imported first.

Gymnasium 1.x has no plugin entry points (the ``gymnasium.envs`` entry-point group and
``load_plugin_envs`` went in 1.0), so nothing registers the ids in a process that never imports
iqlsim. There, name the module in the id: ``gymnasium.make("iqlsim:iqlsim/Grid-v0")`` imports
iqlsim first (docs/planner.md, "In worker processes").
"""

from __future__ import annotations

import sys

GRID_ENV_ID = "iqlsim/Grid-v0"
DIFFDRIVE_ENV_ID = "iqlsim/DiffDrive-v0"


def grid_env_id(world: str) -> str:
    """The id of Grid-v0 on the bundled world ``world``: ``iqlsim/Grid-two_walls-v0``."""
    return f"iqlsim/Grid-{world}-v0"


def bundled_world_names() -> list[str]:
    """The bundled worlds' names, as :func:`worlds.bundled_world_names` gives them, read without
    importing ``iqlsim.worlds`` (numba, YAML), so that registering stays cheap."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.find_spec("iqlsim.worlds")  # imports iqlsim only, not iqlsim.worlds
    folders = spec.submodule_search_locations if spec is not None else None
    return sorted({path.stem for folder in folders or () for path in Path(folder).glob("*.yaml")})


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
    """Register every id (again a no-op): ``Grid-v0`` on ``two_walls`` by default, one
    ``Grid-<world>-v0`` per bundled world (the same env with that ``world``), ``DiffDrive-v0``."""
    import gymnasium

    registered = gymnasium.registry
    grids = {GRID_ENV_ID: {}} | {grid_env_id(name): {"world": name} for name in bundled_world_names()}
    for env_id, kwargs in grids.items():
        if env_id not in registered:
            gymnasium.register(
                id=env_id,
                entry_point="iqlsim.envs:make_grid",
                # None: the env truncates itself after the learners' episode budget on its world.
                max_episode_steps=None,
                kwargs=kwargs,
            )
    if DIFFDRIVE_ENV_ID not in registered:
        gymnasium.register(
            id=DIFFDRIVE_ENV_ID,
            entry_point="iqlsim.envs:make_diffdrive",
            # None: the env truncates itself at its time limit, which grows with the plan's length.
            max_episode_steps=None,
        )


class _RegisterAfterGymnasium:
    """A finder at the head of ``sys.meta_path`` that answers only for ``gymnasium``: it finds
    gymnasium's own spec with the other finders and has its loader register the ids once
    gymnasium's ``__init__`` has run, then leaves ``sys.meta_path``. The spec and the loader
    stay gymnasium's own (only the loader's ``exec_module`` is wrapped, for that one call), so
    ``gymnasium.__spec__``, ``__loader__`` and its resources are as without the hook."""

    is_iqlsim_hook = True  # what _installed looks for: a reloaded module's class is another one

    def __init__(self) -> None:
        self._finding = False

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "gymnasium" or self._finding:
            return None
        import importlib.util

        self._finding = True  # importlib.util.find_spec asks this finder again: answer None there
        try:
            spec = importlib.util.find_spec("gymnasium")
        finally:
            self._finding = False
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return None  # not installed (the import fails as without the hook), or a loader unknown here
        loader, exec_module = spec.loader, spec.loader.exec_module

        def exec_then_register(module) -> None:
            # Off the path first, so that gymnasium's own imports do not come through here; and
            # not in find_spec, as the import system is iterating over sys.meta_path there.
            _uninstall_hook()
            del loader.exec_module  # the loader's own method again
            try:
                exec_module(module)
            except BaseException:
                _install_hook()  # gymnasium failed to import: the next try registers the ids again
                raise
            _register_after_import()

        try:
            loader.exec_module = exec_then_register
        except (AttributeError, TypeError):  # a loader that takes no attribute: import it untouched
            return None
        return spec


def _register_after_import() -> None:
    # An error here would make ``import gymnasium`` itself fail for a bug of iqlsim's: say it
    # instead; gymnasium.make then says the ids are not found.
    try:
        register_envs()
    except Exception as error:
        import warnings

        warnings.warn(
            f"iqlsim could not register its gymnasium env ids: {error!r}", RuntimeWarning, stacklevel=2
        )


def _installed() -> bool:
    return any(getattr(finder, "is_iqlsim_hook", False) for finder in sys.meta_path)


def _install_hook() -> None:
    if not _installed():
        sys.meta_path.insert(0, _RegisterAfterGymnasium())


def _uninstall_hook() -> None:
    sys.meta_path[:] = [finder for finder in sys.meta_path if not getattr(finder, "is_iqlsim_hook", False)]


def _register_now_or_after_gymnasium() -> None:
    if "gymnasium" in sys.modules:
        register_envs()
    else:
        _install_hook()


_register_now_or_after_gymnasium()
