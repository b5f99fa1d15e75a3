"""Report figures drawn with matplotlib's headless Agg backend: learning curves, regret curves and
Fig. 5."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from iqlsim.convergence import regret_curves  # noqa: E402
from iqlsim.planner.algorithms import algo_label  # noqa: E402
from iqlsim.records import counted, protocol_of, protocols_in, values  # noqa: E402
from iqlsim.roles import ordered  # noqa: E402
from iqlsim.stats import column_percentiles, mean_sd  # noqa: E402

#: The most episodes a learning curve draws (every k-th when there are more).
LEARNING_CURVE_POINTS = 1000


def learning_curves_figure(
    runs: Sequence[dict[str, Any]], worlds: Sequence[str], states: Sequence[str], algos
):
    """Steps per episode: median over the runs still training at each episode, with the
    interquartile band, one line per planner and one panel per world (columns) and state
    model and protocol (rows: a protocol's runs are never pooled with another's)."""
    protocols = protocols_in([r for r in runs if r["algo"] in algos]) or ["paper"]
    rows = [(state, protocol) for protocol in protocols for state in states]
    fig, axes = plt.subplots(
        len(rows), len(worlds), figsize=(5.2 * len(worlds), 3.6 * len(rows)), squeeze=False, sharey=True
    )
    order = ordered(algos)
    for i, (state, protocol) in enumerate(rows):
        for j, world in enumerate(worlds):
            ax = axes[i][j]
            for algo in order:
                curves = [
                    r["steps_per_episode"]
                    for r in runs
                    if (r["world"], r["state"], r["algo"]) == (world, state, algo)
                    and protocol_of(r) == protocol
                ]
                if not curves:
                    continue
                length = max(len(c) for c in curves)
                padded = np.full((len(curves), length), np.nan)
                for k, curve in enumerate(curves):
                    padded[k, : len(curve)] = curve
                training = np.sum(~np.isnan(padded), axis=0)
                keep = training >= max(1, len(curves) // 2)  # at least half the runs still training
                episodes = np.arange(1, length + 1)[keep]
                if not episodes.size:
                    continue
                low, median, high = column_percentiles(padded[:, keep], (25, 50, 75))
                # at most LEARNING_CURVE_POINTS drawn (a 10,000-episode budget would make a 10 MB SVG)
                stride = max(1, -(-episodes.size // LEARNING_CURVE_POINTS))
                episodes, low, median, high = (a[::stride] for a in (episodes, low, median, high))
                (line,) = ax.plot(episodes, median, label=algo_label(algo), linewidth=1.3)
                ax.fill_between(
                    episodes, low, high, color=line.get_color(), alpha=0.2, linewidth=0, rasterized=True
                )
            ax.set_yscale("log")
            ax.set_title(
                f"{world} ({state})" + (f", protocol {protocol}" if len(protocols) > 1 else ""), fontsize=10
            )
            ax.set_xlabel("episode")
            if j == 0:
                ax.set_ylabel("steps per episode")
            ax.grid(True, alpha=0.3)
            if ax.lines:
                ax.legend(fontsize=8, ncol=2 if len(ax.lines) > 6 else 1)
    title = "Learning curves: median and interquartile range over runs still training"
    if len(worlds) == 1:  # one panel is narrower than the title: two lines, not a clipped one
        title = "Learning curves: median and interquartile range\nover runs still training"
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


#: Where a greedy path that does not reach the goal is drawn on the regret axis (its regret is
#: unbounded): the top of the axis, labelled so; real regrets are drawn up to it.
FAILED_REGRET = 10.0
#: Relative regrets below this are drawn at it (the axis is logarithmic; 0 is the optimum).
REGRET_FLOOR = 1e-4


def regret_curves_figure(
    runs: Sequence[dict[str, Any]],
    worlds: Sequence[str],
    states: Sequence[str],
    algos: Sequence[str],
    x: str = "episodes",
) -> Figure:
    """The sample-efficiency plot: relative regret of the greedy path (its return's shortfall
    from the learner's own exact optimum, a share of it) against episodes or moves (``x``),
    median and interquartile band over the runs, one line per learner; a panel per world
    (columns) and state model and protocol (rows). A greedy path that fails counts as
    :data:`FAILED_REGRET` (the top), a regret below :data:`REGRET_FLOOR` as the floor."""
    learners = [r for r in runs if r["algo"] in algos]
    protocols = protocols_in(learners) or ["paper"]
    rows = [(state, protocol) for protocol in protocols for state in states]
    curves = regret_curves(learners, x)
    order = ordered(algos)
    fig, axes = plt.subplots(
        len(rows), len(worlds), figsize=(5.4 * len(worlds), 3.5 * len(rows)), squeeze=False, sharey=True
    )
    for i, (state, protocol) in enumerate(rows):
        for j, world in enumerate(worlds):
            ax = axes[i][j]
            for algo in order:
                found = curves.get((protocol, world, state, algo))
                if found is None:
                    continue
                axis, regrets = found
                drawn = np.clip(
                    np.where(np.isinf(regrets), FAILED_REGRET, regrets), REGRET_FLOOR, FAILED_REGRET
                )
                training = np.sum(~np.isnan(drawn), axis=0)
                keep = training >= max(1, drawn.shape[0] // 2)
                if not keep.any():
                    continue
                low, median, high = column_percentiles(drawn[:, keep], (25, 50, 75))
                (line,) = ax.plot(
                    axis[keep], median, label=f"{algo_label(algo)} ({drawn.shape[0]})", linewidth=1.3
                )
                ax.fill_between(  # rasterized: a vector band of 10,000 episodes is megabytes of SVG
                    axis[keep], low, high, color=line.get_color(), alpha=0.18, linewidth=0, rasterized=True
                )
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_ylim(REGRET_FLOOR * 0.8, FAILED_REGRET * 1.25)
            ax.axhline(0.01, color="0.4", linewidth=0.8, linestyle="--")
            ax.axhline(FAILED_REGRET, color="0.6", linewidth=0.6, linestyle=":")
            ax.set_title(f"{world} ({state}), protocol {protocol}", fontsize=10)
            ax.set_xlabel("episode" if x == "episodes" else "moves made")
            if j == 0:
                ax.set_ylabel("relative regret of the greedy path")
            ax.grid(True, alpha=0.3)
            if ax.lines:
                ax.legend(
                    fontsize=7, ncol=2 if len(ax.lines) > 6 else 1, title="learner (runs)", title_fontsize=7
                )
    title = (
        "Relative regret against "
        + ("episodes" if x == "episodes" else "moves")
        + ": median and interquartile band over the runs; dashed: 1% (the oracle's tolerance); "
        f"a path that fails is drawn at {FAILED_REGRET:g} (dotted), a regret below {REGRET_FLOOR:g} at {REGRET_FLOOR:g}"
    )
    fig.suptitle(textwrap.fill(title, width=int(75 * len(worlds))), fontsize=9)
    fig.tight_layout()
    return fig


def _bar_panels(
    runs: Sequence[dict[str, Any]],
    worlds: Sequence[str],
    states: Sequence[str],
    algos: Sequence[str],
    values_of,
    ylabel: str,
    title: str,
) -> Figure:
    """One panel per state model (rows) and world (columns); per planner a bar of the mean of
    ``values_of(runs)`` (the figures of one planner's runs in one block) with a 1-sd error bar,
    one bar per protocol side by side when the runs have several."""
    learners = [r for r in runs if r["algo"] in algos]
    protocols = protocols_in(learners) or ["paper"]
    order = ordered(algos)
    fig, axes = plt.subplots(
        len(states),
        len(worlds),
        # wide enough for the suptitle with one panel, and for every bar with many protocols
        figsize=(
            max(6.4, min(8.0, 1.5 + 0.6 * len(order) * len(protocols)) * len(worlds)),
            3.4 * len(states),
        ),
        squeeze=False,
        layout="constrained",
    )
    width = 0.8 / len(protocols)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, state in enumerate(states):
        for j, world in enumerate(worlds):
            ax = axes[i][j]
            for k, protocol in enumerate(protocols):
                xs, means, sds = [], [], []
                for x, algo in enumerate(order):
                    values = values_of(
                        [
                            r
                            for r in learners
                            if (r["world"], r["state"], r["algo"]) == (world, state, algo)
                            and protocol_of(r) == protocol
                        ]
                    )
                    if not values:
                        continue
                    mean, sd = mean_sd(values)
                    xs.append(x + (k - (len(protocols) - 1) / 2) * width)
                    means.append(mean)
                    sds.append(sd)
                if xs:
                    ax.bar(
                        xs,
                        means,
                        width=width,
                        yerr=sds,
                        capsize=3,
                        color=colours[k % len(colours)],
                        label=protocol if len(protocols) > 1 else None,
                    )
            ax.set_xticks(range(len(order)), [algo_label(a) for a in order])
            ax.set_xlim(-0.5, len(order) - 0.5)
            ax.set_title(f"{world} ({state})", fontsize=10)
            if j == 0:
                ax.set_ylabel(ylabel)
            ax.grid(True, axis="y", alpha=0.3)
            if len(protocols) > 1 and ax.containers:
                ax.legend(fontsize=8, title="protocol", title_fontsize=8)
    fig.suptitle(title, fontsize=11)
    return fig


def _steps_sds(runs: Sequence[dict[str, Any]]) -> list[float]:
    """Per run that counts (iqlsim.records.counted), the sd of its steps per episode."""
    return [mean_sd(r["steps_per_episode"])[1] for r in runs if counted(r)]


def figure_5a(
    runs: Sequence[dict[str, Any]], worlds: Sequence[str], states: Sequence[str], algos: Sequence[str]
) -> Figure:
    """Fig. 5(a): mean episodes to convergence per planner (sd error bars), as Table 1 counts
    them (:func:`iqlsim.records.values`: the converged runs under a stop rule; under a fixed
    budget every run, to its own optimum, one that never got there at its budget); one panel per
    world and state model, one bar per planner (and protocol)."""
    return _bar_panels(
        runs,
        worlds,
        states,
        algos,
        lambda group: values(group, "episodes"),
        "episodes",
        "Fig. 5(a): episodes to convergence (under a fixed budget: to the learner's own optimum,\n"
        "a run that never got there at its budget), mean ± sd over the runs that count",
    )


def figure_5b(
    runs: Sequence[dict[str, Any]], worlds: Sequence[str], states: Sequence[str], algos: Sequence[str]
) -> Figure:
    """Fig. 5(b): per run, the standard deviation of its steps per episode; per planner the mean
    of that over converged runs, with the sd across runs as error bar."""
    return _bar_panels(
        runs,
        worlds,
        states,
        algos,
        _steps_sds,
        "sd of steps per episode",
        "Fig. 5(b): standard deviation of steps per episode within a run\nmean ± sd over the runs that count",
    )
