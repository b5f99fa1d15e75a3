"""How cost grows with the map: training time and steps against free cells, with exponents.

    python benchmarks/bench_growth.py [--sizes 16,24,32,48,64,96,128] [--seeds 3] [--world-seed 0]
        [--depot | --no-depot] [--repeats 3] [--seed-cap-s 60] [--skip-failing-s 3]
        [--out docs/results/growth.png] [--csv docs/results/growth.csv]

Maps: one random world of obstacle density 0.1 per size (``worlds.generate.random_world``,
drawn from --world-seed, start and goal in opposite corners), and the depot ROS map imported at
0.15 m a cell as the shared-maps tests do. Budgets (max_steps, max_episodes) are derived from
each map (planner/budget.py), as by default.

Learners: CQL and NNQL under the early-stop ``settled`` protocol (they converge there), and all
four (CQL, SARSA, NNQL, IQL) under ``paper`` (SARSA and IQL never converge under ``settled``, by
design: docs/planner.md). Each of --seeds training seeds is trained alone in this process
(``planner.train.train_batch`` on one ``RunSpec``, the initial Q-table included, the model built
beforehand) and timed; the kernels are warmed first, so no compile time is counted. Two rules
keep the run within about 15 minutes on a 2-core machine, and every row says when they applied:
a series whose first seed on a map took longer than --seed-cap-s runs that seed only there; a
series that converged in none of its runs on a size, taking more than --skip-failing-s per run
(it spent its whole budget, which measures the budget, not convergence), is not run on the
larger sizes nor on the depot.

Exact solvers, per map (median of --repeats): the Dijkstra references
(``planner.reference.reference_path``, ``shortest`` and ``optimal``) and value iteration
(``planner.optimum.value_iteration``, the solve of ``learner_optimum``) on the classical reward
(CQL's, SARSA's and NNQL's) and on IQL's, noting where Q*'s greedy path misses the goal.

Prints the machine line; one row per map and series (free cells, route moves, converged k/n,
median environment steps, median seconds per run); then each series' growth exponent, the
least-squares slope of log(seconds) and of log(steps) against log(free cells) over the random
sizes on which all its runs converged (listed; the depot is never in a fit); then the total
time. Draws both on log-log axes, the depot as its own marker, the exponents in the legend, and
writes the figure (and the rows as CSV) atomically.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from iqlsim.cli import main as iqlsim_main  # noqa: E402
from iqlsim.io import write_figure_atomic, write_text_atomic  # noqa: E402
from iqlsim.planner import kernel  # noqa: E402
from iqlsim.planner.model import GridModel, build_model  # noqa: E402
from iqlsim.planner.optimum import value_iteration  # noqa: E402
from iqlsim.planner.protocols import protocol_config  # noqa: E402
from iqlsim.planner.reference import reference_path  # noqa: E402
from iqlsim.planner.train import RunSpec, greedy_full_path, train_batch  # noqa: E402
from iqlsim.worlds import World, load_world  # noqa: E402
from iqlsim.worlds.generate import random_world  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DEPOT_SOURCE = ROOT / "tests" / "fixtures" / "maps" / "ros" / "depot.yaml"
DEPOT_CELL_SIZE_M = 0.15
DENSITY = 0.1
LEARNERS = (
    ("cql", "settled"),
    ("nnql", "settled"),
    ("cql", "paper"),
    ("sarsa", "paper"),
    ("nnql", "paper"),
    ("iql", "paper"),
)


def _value_iteration(model: GridModel, reward: str) -> np.ndarray:
    """Q* of one reward on ``model``: the solve inside ``planner.optimum.learner_optimum``,
    called directly so that the time is the solve alone. On the large maps Q*'s greedy path
    under IQL's reward circles instead of reaching the goal (reported in the row's note)."""
    return value_iteration(
        model.next_full, model.reward(reward), model.is_goal_full, model.config.gamma, model.start_full
    )


#: The exact solvers: a label and what it solves on a model.
EXACT: dict[str, Callable[[GridModel], object]] = {
    "shortest": lambda model: reference_path(model, "shortest"),
    "optimal": lambda model: reference_path(model, "optimal"),
    "VI classic": lambda model: _value_iteration(model, "classic"),
    "VI iql": lambda model: _value_iteration(model, "iql"),
}
COLOURS = {"cql": "tab:blue", "nnql": "tab:green", "sarsa": "tab:orange", "iql": "tab:red"}
EXACT_LABEL = {
    "shortest": "Dijkstra shortest",
    "optimal": "Dijkstra optimal",
    "VI classic": "value iteration, classic reward",
    "VI iql": "value iteration, IQL reward",
}
EXACT_STYLE = {
    "shortest": ("black", ":", "s"),
    "optimal": ("dimgray", ":", "D"),
    "VI classic": ("tab:purple", "-.", "^"),
    "VI iql": ("tab:brown", "-.", "v"),
}


@dataclass(frozen=True)
class MapCase:
    name: str
    world: World
    free_cells: int
    route_moves: int
    side: int | None  # the random world's side in cells; None for the depot


@dataclass(frozen=True)
class Row:
    """One series on one map: what its runs (or the exact solver's repeats) measured."""

    case: MapCase
    series: str  # "cql/settled", ..., or an exact solver's label
    runs: int  # 0: not run (see note)
    converged: int
    median_steps: float | None
    median_seconds: float | None
    note: str = ""


def _timed(function, *args):
    start = time.perf_counter()
    value = function(*args)
    return value, time.perf_counter() - start


def _import_depot(directory: Path) -> World:
    """The depot ROS map as a world, imported in this process by the command line, as
    tests/test_world_shared_maps_plan.py does."""
    target = directory / "depot.yaml"
    args = ["world", "import", str(DEPOT_SOURCE), "--cell-size", str(DEPOT_CELL_SIZE_M), "--out", str(target)]
    if iqlsim_main(args) != 0:
        raise SystemExit(f"could not import {DEPOT_SOURCE}")
    return load_world(target)


def _case(name: str, world: World, side: int | None) -> MapCase:
    budget = build_model(world, protocol_config("settled")).budget
    return MapCase(name, world, budget.free_cells, budget.route_moves, side)


def _warm_up() -> None:
    """Compile (or load from numba's cache) every kernel the timings call, on a small world."""
    kernel.warm_up()
    small = random_world(8, 8, DENSITY, np.random.default_rng(0), name="warm-up")
    for algo, protocol in LEARNERS:
        train_batch([RunSpec(build_model(small, protocol_config(protocol)), algo, 0)])
    model = build_model(small, protocol_config("settled"))
    for solve in EXACT.values():
        solve(model)


def _learner_row(case: MapCase, algo: str, protocol: str, seeds: int, seed_cap_s: float) -> Row:
    model = build_model(case.world, protocol_config(protocol))
    steps, seconds, converged, note = [], [], 0, ""
    for seed in range(seeds):
        (result,), elapsed = _timed(train_batch, [RunSpec(model, algo, seed)])
        steps.append(result.total_steps)
        seconds.append(elapsed)
        converged += result.converged
        if seed == 0 and elapsed > seed_cap_s and seeds > 1:
            note = f"seed 0 only (took > {seed_cap_s:g} s)"
            break
    return Row(
        case,
        f"{algo}/{protocol}",
        len(steps),
        converged,
        statistics.median(steps),
        statistics.median(seconds),
        note,
    )


def _exact_row(case: MapCase, label: str, repeats: int) -> Row:
    model = build_model(case.world, protocol_config("settled"))
    solves = [_timed(EXACT[label], model) for _ in range(repeats)]
    note = ""
    if label.startswith("VI") and greedy_full_path(model, solves[0][0], np.arange(model.n_full)) is None:
        note = "Q*'s greedy path never reaches the goal (it circles)"
    return Row(case, label, repeats, repeats, None, statistics.median(s for _, s in solves), note)


def _steps_text(steps: float | None) -> str:
    if steps is None:
        return "-"
    return f"{steps / 1e6:.2f} M" if steps >= 1e5 else f"{steps / 1e3:.1f} k"


def _print_row(row: Row) -> None:
    exact = row.series in EXACT
    converged = "-" if exact else (f"{row.converged}/{row.runs}" if row.runs else "skipped")
    seconds = "-" if row.median_seconds is None else f"{row.median_seconds:.4f}"
    print(
        f"{row.case.name:>16} {row.case.free_cells:>6} {row.case.route_moves:>5}  {row.series:<13} "
        f"{converged:>9} {_steps_text(row.median_steps):>10} {seconds:>10}  {row.note}",
        flush=True,
    )


def _fit(rows: list[Row], value: Callable[[Row], float | None]) -> tuple[float | None, list[Row]]:
    """The slope of log(value) against log(free cells) over the random sizes whose runs all
    converged (every exact solve counts), and the rows that entered it."""
    used = [
        r
        for r in rows
        if r.case.side is not None
        and r.runs > 0
        and r.converged == r.runs
        and value(r) is not None
        and value(r) > 0
    ]
    if len(used) < 2:
        return None, used
    x = np.log([r.case.free_cells for r in used])
    y = np.log([value(r) for r in used])
    return float(np.polyfit(x, y, 1)[0]), used


def _exponent_text(exponent: float | None) -> str:
    return "n/a" if exponent is None else f"{exponent:.2f}"


def _write_csv(path: Path, rows: list[Row]) -> None:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(
        [
            "map",
            "free_cells",
            "route_moves",
            "series",
            "runs",
            "converged",
            "median_steps",
            "median_seconds",
            "note",
        ]
    )
    for r in rows:
        writer.writerow(
            [
                r.case.name,
                r.case.free_cells,
                r.case.route_moves,
                r.series,
                r.runs,
                r.converged if r.series not in EXACT else "",
                "" if r.median_steps is None else int(r.median_steps),
                "" if r.median_seconds is None else f"{r.median_seconds:.6f}",
                r.note,
            ]
        )
    write_text_atomic(path, buffer.getvalue())


def _style(series: str) -> tuple[str, str, str]:
    if series in EXACT:
        return EXACT_STYLE[series]
    algo, protocol = series.split("/")
    return COLOURS[algo], "-" if protocol == "settled" else "--", "o"


def _label(series: str, exponent: float | None, used: list[Row], symbol: str) -> str:
    if series in EXACT:
        name = EXACT_LABEL[series]
    else:
        algo, protocol = series.split("/")
        name = f"{algo.upper()}, {protocol}"
    if exponent is None:
        return f"{name}: no fit (converged on < 2 sizes)"
    sides = [r.case.side for r in used]
    return f"{name}: ${symbol} \\propto n^{{{exponent:.2f}}}$ ({min(sides)}-{max(sides)})"


def _panel(axes, by_series: dict[str, list[Row]], value: Callable[[Row], float | None], symbol: str) -> None:
    for series, rows in by_series.items():
        colour, line, marker = _style(series)
        measured = [r for r in rows if r.runs > 0 and value(r) is not None]
        random_rows = [r for r in measured if r.case.side is not None]
        if not measured:
            continue
        exponent, used = _fit(rows, value)
        axes.plot(
            [r.case.free_cells for r in random_rows],
            [value(r) for r in random_rows],
            color=colour,
            linestyle=line,
            linewidth=1.5,
            label=_label(series, exponent, used, symbol),
        )
        for r in measured:
            all_converged = r.converged == r.runs
            axes.plot(
                r.case.free_cells,
                value(r),
                marker="*" if r.case.side is None else marker,
                markersize=14 if r.case.side is None else 6,
                color=colour,
                markerfacecolor=colour if all_converged else "white",
                linestyle="none",
            )
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.set_xlabel("free cells n")
    axes.grid(True, which="both", alpha=0.3)


def _size_ticks(axes, cases: list[MapCase]) -> None:
    """The maps' names along the top: each random world's side, and the depot."""
    top = axes.twiny()
    top.set_xscale("log")
    top.set_xlim(axes.get_xlim())
    top.set_xticks([c.free_cells for c in cases])
    top.set_xticklabels(
        [f"{c.side}x{c.side}" if c.side is not None else "depot" for c in cases],
        fontsize=8,
        rotation=30,
        ha="left",
    )
    top.minorticks_off()


def _figure(path: Path, rows: list[Row], cases: list[MapCase], title: str) -> None:
    by_series: dict[str, list[Row]] = {}
    for r in rows:
        by_series.setdefault(r.series, []).append(r)
    learners = {s: rs for s, rs in by_series.items() if s not in EXACT}
    figure, (time_axes, steps_axes) = plt.subplots(1, 2, figsize=(16, 9.5))
    _panel(time_axes, by_series, lambda r: r.median_seconds, "t")
    time_axes.set_ylabel("median wall time per training run, or per exact solve (s)")
    time_axes.set_title("wall time (training to convergence or to its budget; exact solvers)", fontsize=10)
    _panel(steps_axes, learners, lambda r: r.median_steps, "\\mathrm{steps}")
    steps_axes.set_ylabel("median environment steps per training run")
    steps_axes.set_title("environment steps", fontsize=10)
    markers = [
        Line2D([], [], color="gray", marker="o", linestyle="none", label="filled: all runs converged"),
        Line2D(
            [],
            [],
            color="gray",
            marker="o",
            markerfacecolor="white",
            linestyle="none",
            label="open: not all converged",
        ),
        Line2D(
            [],
            [],
            color="gray",
            marker="*",
            markersize=14,
            linestyle="none",
            label="star: depot (not in the fits)",
        ),
    ]
    for axes in (time_axes, steps_axes):
        _size_ticks(axes, cases)
        handles, _ = axes.get_legend_handles_labels()
        axes.legend(
            handles=handles + markers,
            fontsize=8.5,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.09),
            ncol=2,
            frameon=False,
        )
    figure.suptitle(title, fontsize=11)
    figure.tight_layout()
    write_figure_atomic(path, figure)  # 110 dpi, and closes the figure


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="16,24,32,48,64,96,128", help="sides of the random square worlds")
    parser.add_argument("--seeds", type=int, default=3, help="training seeds per map and series")
    parser.add_argument("--world-seed", type=int, default=0, help="seed of the random worlds' obstacles")
    parser.add_argument("--depot", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--repeats", type=int, default=3, help="solves per exact solver and map")
    parser.add_argument("--seed-cap-s", type=float, default=60.0)
    parser.add_argument("--skip-failing-s", type=float, default=3.0)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "growth.png")
    parser.add_argument("--csv", type=Path, default=ROOT / "docs" / "results" / "growth.csv")
    args = parser.parse_args()
    began = time.perf_counter()

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or 'cpu'}; "
        f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}"
    )
    sizes = [int(s) for s in args.sizes.split(",")]
    cases = [
        _case(
            f"random-{n}-{n}",
            random_world(n, n, DENSITY, np.random.default_rng(args.world_seed), name=f"random-{n}-{n}"),
            n,
        )
        for n in sizes
    ]
    if args.depot:
        with tempfile.TemporaryDirectory() as directory:
            cases.append(_case("depot", _import_depot(Path(directory)), None))
    _, warm_s = _timed(_warm_up)
    print(
        f"kernels warmed in {warm_s:.2f} s (not counted); {args.seeds} seeds per map and series, one run "
        f"at a time in one process; random worlds of density {DENSITY:g} from world seed {args.world_seed}"
    )
    print(
        f"{'map':>16} {'free':>6} {'route':>5}  {'series':<13} {'converged':>9} {'med steps':>10} "
        f"{'med s':>10}  note"
    )
    rows: list[Row] = []
    failing: dict[str, str] = {}  # series -> why it is no longer run
    for case in cases:
        for algo, protocol in LEARNERS:
            series = f"{algo}/{protocol}"
            if series in failing:
                row = Row(case, series, 0, 0, None, None, failing[series])
            else:
                row = _learner_row(case, algo, protocol, args.seeds, args.seed_cap_s)
                if row.converged == 0 and row.median_seconds > args.skip_failing_s:
                    failing[series] = (
                        f"not run: 0/{row.runs} converged on {case.name} at {row.median_seconds:.0f} s a run"
                    )
            rows.append(row)
            _print_row(row)
        for label in EXACT:
            rows.append(_exact_row(case, label, args.repeats))
            _print_row(rows[-1])

    print(
        "growth exponents: slope of log(median) against log(free cells), random sizes with all runs converged"
    )
    print(f"{'series':<13} {'seconds':>8} {'steps':>8}  sizes in the fit")
    for series in dict.fromkeys(r.series for r in rows):
        own = [r for r in rows if r.series == series]
        time_exponent, used = _fit(own, lambda r: r.median_seconds)
        steps_exponent, _ = _fit(own, lambda r: r.median_steps)
        sides = ", ".join(str(r.case.side) for r in used) or "none"
        print(
            f"{series:<13} {_exponent_text(time_exponent):>8} "
            f"{_exponent_text(steps_exponent if series not in EXACT else None):>8}  {sides}"
        )

    title = (
        f"Cost against map size: random worlds of density {DENSITY:g} ({sizes[0]}x{sizes[0]} to "
        f"{sizes[-1]}x{sizes[-1]}) and the depot map; medians of {args.seeds} seed(s) a series; exponents fitted "
        f"over the sizes on which every run converged\n{platform.machine()}, {os.cpu_count()} cores "
        f"(shared with other work), python {platform.python_version()}, numba {numba.__version__}"
    )
    _figure(args.out, rows, cases, title)
    _write_csv(args.csv, rows)
    print(f"wrote {args.out} and {args.csv}; whole benchmark {time.perf_counter() - began:.0f} s")


if __name__ == "__main__":
    main()
