"""Fig. 5 of the paper: bars of episodes and of the spread of steps per episode."""

import numpy as np
import pytest
from matplotlib.container import BarContainer
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine

from iqlsim.plots import figure_5a, figure_5b


def run(algo, seed, episodes, steps, world="two_walls", state="cell", protocol=None, converged=True):
    out = {
        "world": world,
        "algo": algo,
        "state": state,
        "seed": seed,
        "converged": converged,
        "episodes": episodes,
        "steps_per_episode": steps,
    }
    if protocol is not None:
        out["protocol"] = protocol
    return out


RUNS = [
    run("cql", 0, 100, [10, 20, 30]),  # sd 10
    run("cql", 1, 120, [10, 30, 50]),  # sd 20
    run("cql", 2, 5000, [1, 1000], converged=False),  # enters no bar
    run("iql", 0, 60, [5, 5, 5]),  # sd 0
    run("iql", 1, 80, [4, 6]),  # sd sqrt 2
    run("cql", 0, 200, [1, 2], world="mixed_obstacles"),
    run("iql", 0, 90, [1, 3], world="mixed_obstacles"),
    run("optimal", 0, 0, []),  # an exact reference: no bar
]
WORLDS = ["two_walls", "mixed_obstacles"]


def bars(ax):
    return [patch for c in ax.containers if isinstance(c, BarContainer) for patch in c.patches]


@pytest.mark.parametrize("figure", [figure_5a, figure_5b])
def test_one_panel_per_world_and_state_one_bar_per_planner(figure):
    fig = figure(RUNS, WORLDS, ["cell"], ["cql", "iql"])
    assert isinstance(fig, Figure) and isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)
    assert len(fig.axes) == 2
    assert [len(bars(ax)) for ax in fig.axes] == [2, 2]
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["CQL", "IQL"]
    assert fig.axes[1].get_title() == "mixed_obstacles (cell)"
    assert fig.get_suptitle().startswith("Fig. 5(")


def test_figure_5a_bars_are_mean_episodes_of_converged_runs():
    fig = figure_5a(RUNS, WORLDS, ["cell"], ["cql", "iql"])
    heights = [bar.get_height() for bar in bars(fig.axes[0])]
    assert heights == pytest.approx([110.0, 70.0])
    (container,) = [c for c in fig.axes[0].containers if isinstance(c, BarContainer)]
    _, _, (lines,) = container.errorbar.lines  # the sd error bars
    tops = [segment[1][1] for segment in lines.get_segments()]
    assert tops == pytest.approx([110.0 + np.std([100, 120], ddof=1), 70.0 + np.std([60, 80], ddof=1)])


def test_figure_5b_bars_are_mean_sd_of_steps_per_episode():
    fig = figure_5b(RUNS, WORLDS, ["cell"], ["cql", "iql"])
    heights = [bar.get_height() for bar in bars(fig.axes[0])]
    assert heights == pytest.approx([15.0, np.sqrt(2) / 2])


def test_several_protocols_put_their_bars_side_by_side():
    runs = RUNS + [run(a, 5, 50, [1, 2], protocol="constant") for a in ("cql", "iql")]
    fig = figure_5a(runs, WORLDS, ["cell", "cell_heading"], ["cql", "iql"])
    assert len(fig.axes) == 4  # two states by two worlds
    assert [len(bars(ax)) for ax in fig.axes] == [4, 2, 0, 0]
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["paper", "constant"]


def test_the_learning_curves_title_fits_a_one_world_figure():
    from iqlsim.plots import learning_curves_figure

    runs = [
        {"world": "two_walls", "state": "cell", "algo": algo, "steps_per_episode": [50, 40, 30]}
        for algo in ("cql", "iql")
    ]
    fig = learning_curves_figure(runs, ["two_walls"], ["cell"], ["cql", "iql"])
    fig.canvas.draw()
    box = fig._suptitle.get_window_extent()
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width


def test_the_field_colour_bar_says_what_it_shows():
    import numpy as np

    from iqlsim.worlds import resolve_world
    from iqlsim.worlds.render import render_world

    world = resolve_world("two_walls")
    field = np.linspace(0, 1, world.width * world.height).reshape(world.height, world.width)
    plain = render_world(world, field=field)
    labelled = render_world(world, field=field, field_label=("U, Eq. 2", "gain/cell"))
    middle = slice(plain.shape[0] // 2 - 20, plain.shape[0] // 2 + 20)
    text_column = slice(world.width * 24 + 6 + 24 + 4, None)
    assert (labelled[middle, text_column] != plain[middle, text_column]).any()


def test_every_figure_is_written_as_png_and_svg_the_same_bytes_every_time(tmp_path):
    """An SVG beside each PNG, and neither carries a date or a random id: the same figure twice
    gives the same bytes (matplotlib salts its SVG ids with a random value unless told not to)."""
    from iqlsim.io import write_figure_atomic

    for folder in ("a", "b"):
        write_figure_atomic(
            tmp_path / folder / "figure_5a.png", figure_5a(RUNS, WORLDS, ["cell"], ["cql", "iql"])
        )
    svg = (tmp_path / "a" / "figure_5a.svg").read_bytes()
    assert svg.startswith(b"<?xml") and b"<svg" in svg and b"<dc:date>" not in svg
    assert svg == (tmp_path / "b" / "figure_5a.svg").read_bytes()
    assert (tmp_path / "a" / "figure_5a.png").read_bytes() == (tmp_path / "b" / "figure_5a.png").read_bytes()
