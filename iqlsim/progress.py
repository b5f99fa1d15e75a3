"""What training shows while it runs, on stderr only, and what an unconverged run says at its end.

Progress is a tqdm bar when stderr is a terminal, a plain line every :data:`LINE_INTERVAL_S`
seconds when it is not (a CI log, a pipe), and nothing with ``--quiet``. It never reaches stdout
or an output file, and it only reads what the trainer reports (:class:`planner.train.TrainProgress`),
so the outputs are the same byte for byte with and without it.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TextIO

from tqdm import tqdm

from iqlsim.planner.config import REFERENCES
from iqlsim.planner.protocols import parse_protocol

if TYPE_CHECKING:  # the trainer (and numba with it) is not needed to show progress: simulate has none
    from iqlsim.planner.train import TrainProgress, TrainResult

#: Seconds between two plain progress lines (stderr not a terminal).
LINE_INTERVAL_S = 5.0

#: The kinds of learner that do not settle under the ``settled`` protocol, by design
#: (docs/planner.md), and why: read from the learner table (:func:`learner_kind`), so the
#: ablation's variants with Alg. 3 are told what IQL is.
UNSETTLED_LEARNERS = {
    "sarsa": "its targets follow its own exploring moves, so its values keep moving",
    "alg3": "Alg. 2 never re-tests the moves away from the goal",
}


def learner_kind(algo: str) -> str:
    """``alg3`` (Alg. 3's action selection: IQL and the variants with it), ``sarsa`` (SARSA's
    update) or ``q`` (epsilon-greedy Q-learning), from the learner table; ``q`` for a name
    the table does not know (a reference)."""
    from iqlsim.planner.algorithms import LEARNERS, get_algorithm

    if algo not in LEARNERS:
        return "q"
    algorithm = get_algorithm(algo)
    if algorithm.selection == "improved":
        return "alg3"
    return "sarsa" if algorithm.update == "sarsa" else "q"


def percent(share: float) -> str:
    """A tolerance or share as a percentage with the digits it has (1%, 0.5%)."""
    return f"{100 * share:g}%"


def progress_mode(quiet: bool, stream: TextIO) -> str:
    """``off`` (quiet), ``bar`` (a terminal) or ``lines`` (anything else)."""
    if quiet:
        return "off"
    isatty = getattr(stream, "isatty", None)
    return "bar" if isatty is not None and isatty() else "lines"


def _greedy(state: TrainProgress, short: bool = False) -> str:
    if state.greedy_length_cells is None:
        if short:
            return "greedy: no path"
        return "the greedy path does not reach the goal" + ("" if state.episodes else " yet")
    if short:
        return f"greedy {state.greedy_length_cells:.2f} cells, unchanged {state.stable_episodes} (K={state.window})"
    return (
        f"greedy path {state.greedy_length_cells:.2f} cells, unchanged {state.stable_episodes} "
        f"episode{'' if state.stable_episodes == 1 else 's'} (window {state.window})"
    )


def _run_state(state: TrainProgress, short: bool = False) -> str:
    if short:
        return f"ep {state.episodes:,}/{state.max_episodes:,}, {state.total_steps:,} steps, {_greedy(state, True)}"
    return f"episode {state.episodes:,}/{state.max_episodes:,}, {state.total_steps:,} steps, {_greedy(state)}"


def _advance(bar: tqdm, n: int) -> None:
    """Move ``bar`` to ``n`` and redraw it (its postfix may have changed when ``n`` did not);
    the reports come at most every 0.2 s, so redrawing each is cheap."""
    if n != bar.n:
        bar.update(n - bar.n)
    bar.refresh()


class _Reporter:
    """The shared part: where progress goes, how, and the clock of the plain lines."""

    def __init__(self, prefix: str, quiet: bool, stream: TextIO | None, clock: Callable[[], float]):
        self.prefix = prefix
        self.stream = sys.stderr if stream is None else stream
        self.mode = progress_mode(quiet, self.stream)
        self.clock = clock
        self.started = clock()
        self.last_line = self.started
        self.lines = 0
        self.bar: tqdm | None = None

    def _line_due(self) -> bool:
        return self.mode == "lines" and self.clock() - self.last_line >= LINE_INTERVAL_S

    def _line(self, text: str) -> None:
        self.last_line = self.clock()
        self.lines += 1
        print(f"{self.prefix}: {text}, {self.last_line - self.started:.0f} s", file=self.stream, flush=True)

    def _bar(self, total: int, unit: str, desc: str) -> tqdm:
        if self.bar is None:
            self.bar = tqdm(total=total, unit=unit, desc=desc, file=self.stream, dynamic_ncols=True)
        return self.bar

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


class CountProgress(_Reporter):
    """A phase made of like items (plans driven, frames of a video, figures drawn): a bar of
    ``total`` (a plain count where it is None) on a terminal, ``PREFIX: WHAT: DONE/TOTAL UNIT, T s``
    every :data:`LINE_INTERVAL_S` otherwise, and a last line at the end if any was printed.
    Call :meth:`update` as items finish, :meth:`close` (or leave the ``with`` block) at the end."""

    def __init__(
        self,
        prefix: str,
        what: str,
        total: int | None,
        unit: str,
        quiet: bool = False,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__(prefix, quiet, stream, clock)
        self.what, self.total, self.unit = what, total, unit
        self.done = 0
        if self.mode == "bar":
            self.bar = tqdm(
                total=total, unit=f" {unit}", desc=what, file=self.stream, dynamic_ncols=True, leave=False
            )

    def _text(self) -> str:
        of = "" if self.total is None else f"/{self.total:,}"
        return f"{self.what}: {self.done:,}{of} {self.unit}"

    def update(self, n: int = 1) -> None:
        self.done += n
        if self.bar is not None:
            _advance(self.bar, self.done)
        elif self._line_due():
            self._line(self._text())

    def set(self, done: int, total: int | None = None) -> None:
        """Move to ``done`` items (a count reported rather than counted), of ``total`` if the
        phase now knows it."""
        if total is not None and total != self.total:
            self.total = total
            if self.bar is not None:
                self.bar.total = total
        self.update(done - self.done)

    def close(self) -> None:
        if self.mode == "lines" and self.lines:
            self._line(f"{self._text()}, done")
            self.lines = 0
        super().close()


class RunProgress(_Reporter):
    """One training run (``iqlsim plan``, ``iqlsim run``): its episodes (a bar of the episode
    limit), steps and the greedy path's length. Call it with each :class:`TrainProgress`."""

    def __init__(
        self,
        prefix: str,
        label: str,
        quiet: bool = False,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__(prefix, quiet, stream, clock)
        self.label = label

    def __call__(self, state: TrainProgress) -> None:
        if self.mode == "bar":
            bar = self._bar(state.max_episodes, "ep", self.label)
            bar.set_postfix_str(f"{state.total_steps:,} steps, {_greedy(state, short=True)}", refresh=False)
            _advance(bar, state.episodes)
            if state.done:  # now, not after the optimum and the files: the bar times the training
                self.close()
        elif self._line_due() or (state.done and self.lines):
            self._line(f"{self.label}: {_run_state(state)}{', done' if state.done else ''}")


class BatchProgress(_Reporter):
    """A batch of runs (``iqlsim compare``): runs done of ``total_runs`` and the steps they made,
    from ``run_done`` (also when the runs are in worker processes), plus the run under way from
    ``progress`` when they are trained here. ``describe_run(index)`` names a run."""

    def __init__(
        self,
        prefix: str,
        total_runs: int,
        describe_run: Callable[[int], str],
        quiet: bool = False,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__(prefix, quiet, stream, clock)
        self.total_runs = total_runs
        self.describe_run = describe_run
        self.done_runs = 0
        self.done_steps = 0
        self.current: tuple[int, TrainProgress] | None = None
        if self.mode == "bar":
            self._bar(total_runs, "run", "training")

    def _steps(self) -> int:
        under_way = 0 if self.current is None else self.current[1].total_steps
        return self.done_steps + under_way

    def _show(self, finished: bool = False) -> None:
        if self.mode == "bar":
            text = f"{self._steps():,} steps"
            if self.current is not None:
                index, state = self.current
                text += f"; {self.describe_run(index)}: ep {state.episodes:,}/{state.max_episodes:,}"
            self.bar.set_postfix_str(text, refresh=False)
            _advance(self.bar, self.done_runs)
            if finished:  # now, not after the optima and the report: the bar times the training
                self.close()
            return
        if self._line_due() or (finished and self.lines):
            text = f"training: {self.done_runs}/{self.total_runs} runs done, {self._steps():,} steps"
            if self.current is not None:
                index, state = self.current
                text += f"; {self.describe_run(index)}: {_run_state(state)}"
            self._line(text)

    def progress(self, index: int, state: TrainProgress) -> None:
        self.current = (index, state)
        self._show()

    def run_done(self, index: int, result: TrainResult) -> None:
        if self.current is not None and self.current[0] == index:
            self.current = None  # its steps are the result's now
        self.done_runs += 1
        self.done_steps += result.total_steps
        self._show(finished=self.done_runs == self.total_runs)


def unconverged_reason(record: dict[str, Any]) -> str | None:
    """Why a run (a ``plan.json`` record) stopped unconverged: ``unsettled`` (SARSA or IQL under
    the ``settled`` protocol, which they do not meet by design), ``cut`` (most episodes were cut
    at max_steps) or ``limit`` (the episode limit); None when it converged or is a reference.
    The budget is read from the record's config, which holds the numbers the run was trained
    with (0 resolved from the map)."""
    if record["algo"] in REFERENCES or record["converged"]:
        return None
    if record["config"].get("stop_rule") == "none":
        return "short"  # a fixed budget, judged by the oracle: not at its optimum at the end
    settled = parse_protocol(record["protocol"])[0] == "settled"
    if learner_kind(record["algo"]) in UNSETTLED_LEARNERS and settled:
        return "unsettled"
    steps = record["steps_per_episode"]
    cut = sum(1 for moves in steps if moves == record["config"]["max_steps"])
    return "cut" if steps and 2 * cut > len(steps) else "limit"


def _unsettled(algo: str, protocol_option: str) -> str:
    from iqlsim.planner.algorithms import algo_label

    why = UNSETTLED_LEARNERS[learner_kind(algo)]
    return (
        f"{algo_label(algo)} does not settle under the 'settled' protocol, by design ({why}; "
        f"docs/planner.md): {protocol_option} anneal trains a fixed budget and judges it against the exact "
        f"optimum, {protocol_option} paper gives the paper's stopping rule"
    )


#: What helps, by reason, once the numbers are left out (a batch's runs differ in them).
RAISE_STEPS = (
    "raise --max-steps, or leave it 0 (the default, derived from the map) and raise --steps-per-free-cell"
)
RAISE_EPISODES = (
    "raise --max-episodes, or leave it 0 (the default, derived from the map) and raise --episodes-per-move"
)


def unconverged_hint(record: dict[str, Any], protocol_option: str = "--protocol") -> str | None:
    """Why a run stopped unconverged and which option would help, in one line (with the run's
    numbers); None when it converged (:func:`unconverged_reason`)."""
    reason = unconverged_reason(record)
    if reason is None:
        return None
    config = record["config"]
    if reason == "unsettled":
        return _unsettled(record["algo"], protocol_option)
    if reason == "short":
        regret = (record.get("oracle") or {}).get("final_relative_regret")
        where = (
            "does not reach the goal"
            if regret is None
            else f"is {_share(regret)} below its own exact optimum"
        )
        advice = _SHORT_ADVICE.get(
            learner_kind(record["algo"]), f"a longer budget may help ({_budget_option(record)})"
        )
        return (
            f"after its {record['episodes_trained']:,}-episode budget its greedy path {where} "
            f"(within {percent(config.get('optimum_tolerance', 0.01))} counts); {advice}"
        )
    if reason == "cut":
        steps = record["steps_per_episode"]
        cut = sum(1 for moves in steps if moves == config["max_steps"])
        trapped = FIELD_TRAP if learner_kind(record["algo"]) == "alg3" else ""
        return (
            f"{cut:,} of its {len(steps):,} episodes were cut at {config['max_steps']:,} moves{trapped}: "
            f"{RAISE_STEPS}"
        )
    if (record.get("budget") or {}).get("capped"):  # the cap bound: raising per move does nothing
        return f"it stopped at its limit of {record['episodes_trained']:,} episodes: raise {_budget_option(record)}"
    per_move = config.get("episodes_per_move")
    now = f" (now {per_move:g} per move of the route)" if per_move is not None else ""
    return f"it stopped at its limit of {record['episodes_trained']:,} episodes: {RAISE_EPISODES}{now}"


#: Why IQL's episodes end at the cut on mazes and large maps (docs/planner.md, "The maps people
#: bring"): a longer cut alone seldom helps there.
FIELD_TRAP = (
    " (IQL's field, Eq. 2-3, and Alg. 2's moves towards the goal lead it into dead ends on mazes and large "
    "maps, docs/planner.md)"
)


def shortfall(regret: dict[str, Any]) -> str:
    """How far a path's return falls short of its optimum's (a ``regret`` dict of plan.json): a
    share of the optimum where the optimum is at least as large as the shortfall, otherwise in
    the reward's own units, since a share of a return near 0 ("1460.5%") says nothing."""
    relative, absolute = regret.get("relative_regret"), regret["regret"]
    if relative is not None and relative <= 1.0:
        return _share(relative)
    return f"{absolute:.2f} (in reward; the optimum's return is only {regret['optimum_return']:.2f})"


def _share(relative: float) -> str:
    """A relative regret as a share of the optimum, with the digits it needs."""
    if relative >= 0.1:
        return f"{relative:.1%}"
    return f"{relative:.2%}" if relative >= 0.0001 else "less than 0.01%"


#: Why a learner ends a fixed budget short of its optimum, and what may help (docs/planner.md).
_SHORT_ADVICE = {
    "alg3": (
        "IQL explores only towards the goal (Alg. 2), so it seldom values the moves away from it that its "
        "optimum may need, and more episodes do not always help (docs/planner.md, 'IQL taken apart')"
    ),
    "sarsa": (
        "SARSA's on-policy values follow its exploring moves and settle on a loop as exploration ends "
        "(docs/planner.md); --algo cql learns this map's optimum"
    ),
}


def batch_hint(reason: str, algo: str, protocol_option: str = "--protocols") -> str:
    """:func:`unconverged_hint` for a group of runs of one learner that stopped for ``reason``."""
    if reason == "unsettled":
        return _unsettled(algo, protocol_option)
    if reason == "short":
        return "they ended their budget short of their own exact optimum; " + _SHORT_ADVICE.get(
            learner_kind(algo), RAISE_EPISODES
        )
    if reason == "cut":
        return f"most of their episodes were cut at the step limit: {RAISE_STEPS}"
    return f"they stopped at their episode limit: {RAISE_EPISODES}"


#: What may give a learner a plan where its greedy path failed, by learner (docs/planner.md).
_NO_PLAN_ADVICE = {
    "alg3": (
        "IQL explores only towards the goal (Alg. 2) and its field (Eq. 2-3) leads into dead ends on mazes and "
        "large maps: a longer budget may help ({budget}), and --algo cql or "
        "--algo optimal plans this map"
    ),
    "sarsa": (
        "SARSA's values follow its own exploring moves and its greedy path often loops (docs/planner.md): try "
        "--algo cql, or --algo optimal"
    ),
}
_NO_PLAN_DEFAULT = (
    "a longer budget may help ({budget}), or exploring starts "
    "(--exploring-starts 1); --algo optimal plans this map exactly"
)


def _budget_option(record: dict[str, Any]) -> str:
    """Which option sets this run's episode budget, and its value: ``--max-episodes`` when given,
    ``--max-derived-episodes`` when the derived budget was capped, else ``--episodes-per-move``."""
    config, budget = record["config"], record.get("budget") or {}
    if "max_episodes" not in (budget.get("derived") or ["max_episodes"]):
        return f"--max-episodes, now {record['episodes_trained']:,}"
    if budget.get("capped"):
        return f"--max-derived-episodes, now {config.get('max_derived_episodes', 0):,}, or --max-episodes"
    return f"--episodes-per-move, now {config.get('episodes_per_move', 0.0):g}"


def no_plan_hint(record: dict[str, Any]) -> str:
    """Why a learner (a ``plan.json`` record with no waypoints) gave no plan, and what may help,
    in one line (the message of :class:`iqlsim.errors.NoPlan`)."""
    config = record["config"]
    steps = record["steps_per_episode"]
    cut = sum(1 for moves in steps if moves == config["max_steps"])
    text = (
        f"{record['algo']} trained {record['episodes_trained']:,} episodes under protocol "
        f"'{record['protocol']}' and its greedy path from the start does not reach the goal (it runs into a "
        "wall or loops); plan.json records the run with plan_found: false"
    )
    if steps and 2 * cut > len(steps):
        text += f"; {cut:,} of its episodes were cut at {config['max_steps']:,} moves ({RAISE_STEPS})"
    advice = _NO_PLAN_ADVICE.get(learner_kind(record["algo"]), _NO_PLAN_DEFAULT)
    budget = _budget_option(record)
    return f"{text}; {advice.format(budget=budget)}"


def warn_unconverged(command: str, record: dict[str, Any], stream: TextIO | None = None) -> None:
    """One line on stderr for a run that stopped unconverged: why, and the option that helps."""
    hint = unconverged_hint(record)
    if hint is not None:
        what = "reach its own optimum" if unconverged_reason(record) == "short" else "converge"
        print(f"{command}: the run did not {what}; {hint}", file=sys.stderr if stream is None else stream)
