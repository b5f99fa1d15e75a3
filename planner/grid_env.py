"""The grid world as a gymnasium env, stepping through the same precomputed tables as the learners."""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.model import N_HEADINGS, NO_HEADING, build_model
from iqlsim.worlds import ACTION_NAMES, World, resolve_world
from iqlsim.worlds.lattice import free_regions
from iqlsim.worlds.render import render_world

HUMAN_RENDER_REFUSAL = (
    "Grid-v0 has no 'human' render mode (it opens no window, and pygame is not a dependency of "
    "iqlsim): make it with render_mode='ansi' and print env.render(), or with render_mode='rgb_array' "
    "and wrap it in gymnasium.wrappers.RecordVideo (needs moviepy: pip install 'iqlsim[video]')"
)


class GridEnv(gym.Env):
    """
    ## Description
    A mobile robot on an 8-connected grid (the paper's §2.2) must go from the start cell to the
    goal cell. Diagonal moves may not cut an obstacle's corner. A move into an obstacle, off the
    grid or across a corner is a collision: the robot stays where it is.

    ## Action Space
    ``Discrete(8)``: the paper's actions 1..8 as 0..7: up, right-up, right, right-down, down,
    left-down, left, left-up (Fig. 1).

    ## Observation Space
    ``Discrete(n)``: with ``state="cell"`` (the paper's) the cell index ``y * width + x``
    (``n = width * height``); with ``state="cell_heading"`` the cell and the previous move,
    ``cell * 9 + heading`` with heading 8 before the first move (``n = 9 * width * height``).
    ``info`` always holds ``cell`` as ``(x, y)`` and ``heading``.

    ## Rewards
    ``reward="iql"`` (default): the paper's Alg. 4 reward: minus the step cost per cell
    travelled, the goal reward on reaching the goal, the collision reward for a collision, and
    costs for 45/90/135/180-degree turns and for entering a cell near an obstacle.
    ``reward="classic"``: steps, collisions and the goal only (§2.3). Values from
    :class:`planner.config.PlannerConfig`.

    ## Starting State
    The world's start cell, with no previous move. With ``random_start=True`` each reset draws
    the start uniformly from the free cells connected to the goal (but the goal); with
    ``random_goal=True`` it draws the goal uniformly from the free cells connected to the start
    (but a fixed start), then the start if that is random too. The draws come from the env's
    ``np_random``, so ``reset(seed=s)`` repeats them exactly; a reset without a seed goes on
    with the same generator. The observation does not hold the goal (``info["goal"]`` does):
    with random goals, give a policy the goal yourself (an observation wrapper).

    ``reset(options=...)`` takes ``start`` and ``goal`` (``(x, y)`` free cells; a new goal
    rebuilds the reward tables) and ``world`` (a :class:`worlds.World`, a file or a bundled
    name), and refuses any other key. A ``start`` is for that episode; a new ``goal`` or
    ``world`` stays until another is given. A cell given as an option is used instead of a draw.

    ## Episode End
    Terminated on reaching the goal. Truncated after as many moves as the learners' episodes
    on this world (``config.max_steps``; 0, the default, derives it from the map:
    :mod:`planner.budget`), available as ``env.unwrapped.max_steps``.

    ## Arguments
    ``world`` (a :class:`worlds.World`, a world file path or a bundled name; default
    ``two_walls``; ``gymnasium.make("iqlsim/Grid-u_trap-v0")`` is the env on ``u_trap``),
    ``config``, ``reward``, ``random_start`` and ``random_goal`` (Starting State), ``render_mode``
    (``"rgb_array"``, the map with the cells visited so far, or ``"ansi"``, the map as text with
    the robot as ``R``). There is no ``"human"`` mode: it is refused with a message naming what
    to use instead.
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(
        self,
        world: World | str = "two_walls",
        config: PlannerConfig | None = None,
        reward: str = "iql",
        render_mode: str | None = None,
        random_start: bool = False,
        random_goal: bool = False,
    ):
        if render_mode == "human":
            raise ValueError(HUMAN_RENDER_REFUSAL)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: choose one of {self.metadata['render_modes']}")
        if reward not in ("iql", "classic"):
            raise ValueError(f"reward {reward!r}: choose 'iql' or 'classic'")
        self.config = (config or PlannerConfig()).validate()
        self._reward_kind = reward
        self.random_start = bool(random_start)
        self.random_goal = bool(random_goal)
        self.action_space = spaces.Discrete(len(ACTION_NAMES))
        self.render_mode = render_mode
        self._set_world(resolve_world(world) if isinstance(world, str) else world)
        self._full = self.model.start_full
        self._moves = 0
        self._trail: list[tuple[int, int]] = []

    def _set_world(self, world: World) -> None:
        """The world (and goal) that stays until an option changes it: ``self.world`` is the
        episode's, which differs from it only in a drawn goal."""
        self._world = world
        self._regions: np.ndarray | None = None  # free regions' labels [y, x], drawn from lazily
        self._use(world)

    def _use(self, world: World) -> None:
        self.world = world
        self.model = build_model(world, self.config)
        self._reward = self.model.reward(self._reward_kind)
        self._obs_of_full = self.model.obs_of_full(self.config.state)
        self.observation_space = spaces.Discrete(self.model.n_obs(self.config.state))
        self.max_steps = self.model.config.max_steps

    def _info(self) -> dict[str, Any]:
        cell, heading = divmod(self._full, N_HEADINGS)
        return {"cell": self.model.cell_xy(cell), "heading": heading, "goal": self.world.goal}

    RESET_OPTIONS = ("start", "goal", "world")

    def _free_cell(self, world: World, key: str, value) -> tuple[int, int]:
        x, y = (int(v) for v in value)
        if not (0 <= x < world.width and 0 <= y < world.height) or world.obstacles[y, x]:
            raise ValueError(f"reset option {key}={value!r} is not a free cell of {world.name}")
        return x, y

    def _draw(self, near: tuple[int, int], but: tuple[int, int] | None, what: str) -> tuple[int, int]:
        """A cell drawn uniformly by ``np_random`` from the free region of ``near`` (the cells
        it connects to), ``but`` excluded; in y-major order, so a seed gives the same cell on
        every machine."""
        if self._regions is None:
            _, self._regions = free_regions(self._world.obstacles)
        ys, xs = np.nonzero(self._regions == self._regions[near[1], near[0]])
        if but is not None:
            keep = (xs != but[0]) | (ys != but[1])
            xs, ys = xs[keep], ys[keep]
        if len(xs) == 0:
            raise ValueError(
                f"no free cell connected to {near} on {self._world.name} to draw the {what} from"
            )
        index = int(self.np_random.integers(len(xs)))
        return int(xs[index]), int(ys[index])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        unknown = sorted(set(options) - set(self.RESET_OPTIONS))
        if unknown:
            raise ValueError(
                f"reset options {', '.join(map(repr, unknown))} are not known: give any of {', '.join(self.RESET_OPTIONS)}"
            )
        # Every option is checked before any changes the env.
        world = self._world
        if "world" in options:
            world = resolve_world(options["world"]) if isinstance(options["world"], str) else options["world"]
        start = self._free_cell(world, "start", options["start"]) if "start" in options else None
        goal = self._free_cell(world, "goal", options["goal"]) if "goal" in options else world.goal
        if "world" in options or "goal" in options:
            self._set_world(dataclasses.replace(world, goal=goal))
        if self.random_goal and "goal" not in options:
            fixed_start = start if start is not None else (None if self.random_start else world.start)
            goal = self._draw(world.start if fixed_start is None else fixed_start, fixed_start, "goal")
        if start is None:
            start = self._draw(goal, goal, "start") if self.random_start else world.start
        if goal != self.world.goal:
            self._use(dataclasses.replace(world, goal=goal))  # the drawn goal's reward tables
        self._full = self.model.cell_index(*start) * N_HEADINGS + NO_HEADING
        self._moves = 0
        self._trail = [self._info()["cell"]]
        return int(self._obs_of_full[self._full]), self._info()

    def step(self, action):
        action = int(action)
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in Discrete(8)")
        reward = float(self._reward[self._full, action])
        self._full = int(self.model.next_full[self._full, action])
        terminated = bool(self.model.is_goal_full[self._full])
        self._moves += 1
        truncated = not terminated and self._moves >= self.max_steps
        info = self._info()
        if info["cell"] != self._trail[-1]:
            self._trail.append(info["cell"])
        return int(self._obs_of_full[self._full]), reward, terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return render_world(self.world, path=self._trail if len(self._trail) > 1 else None)
        if self.render_mode == "ansi":
            x, y = self._info()["cell"]
            rows = [list(row) for row in self.world.grid_rows()]
            rows[self.world.height - 1 - y][x] = "R"
            heading = self._full % N_HEADINGS
            moved = "none yet" if heading == NO_HEADING else ACTION_NAMES[heading]
            return "\n".join("".join(row) for row in rows) + f"\nrobot at {(x, y)}, last move: {moved}\n"
        return None
