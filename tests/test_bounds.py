"""Options bounded by what makes sense (issue 12: no upper bounds, '--out ""')."""

from __future__ import annotations

import pytest

from iqlsim.cli import main


@pytest.mark.parametrize(
    "command",
    [
        ["compare", "--runs", "1"],
        ["plan", "--world", "two_walls", "--algo", "shortest"],
        ["simulate", "--plan", "plan.json"],
        ["world", "new", "--size", "5x5"],
    ],
)
def test_an_empty_out_is_refused_not_the_current_folder(tmp_path, monkeypatch, capsys, command):
    monkeypatch.chdir(tmp_path)
    assert main([*command, "--out", ""]) == 2
    assert "argument --out: empty: give a folder or file" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_compare_refuses_a_thousand_workers(tmp_path, capsys):
    assert main(["compare", "--runs", "1", "--jobs", "1000", "--out", str(tmp_path / "o")]) == 2
    assert "--jobs 1000: must be a whole number from 1 to 256" in capsys.readouterr().err


def test_more_workers_than_runs_start_only_as_many(monkeypatch):
    import iqlsim.workers as workers

    seen = []

    class Recording(workers.ProcessPoolExecutor):
        def __init__(self, max_workers=None, **kwargs):
            seen.append(max_workers)
            super().__init__(max_workers=max_workers, **kwargs)

    monkeypatch.setattr(workers, "ProcessPoolExecutor", Recording)
    from iqlsim.planner.config import PlannerConfig
    from iqlsim.planner.model import build_model
    from iqlsim.planner.train import RunSpec, train_batch
    from iqlsim.worlds import resolve_world

    model = build_model(resolve_world("two_walls"), PlannerConfig(protocol="paper").validate())
    train_batch([RunSpec(model, "cql", seed) for seed in range(2)], jobs=64)
    assert seen == [2]
