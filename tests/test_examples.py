"""The example scripts as a user first meets them: each one's ``--help`` runs and lists its settings."""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from iqlsim.options import add_options

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))


def test_the_examples_folder_holds_the_documented_examples():
    assert {path.name for path in EXAMPLES} >= {"train_sb3.py", "residual_diffdrive.py"}


@pytest.mark.parametrize("example", EXAMPLES, ids=[path.name for path in EXAMPLES])
def test_every_example_prints_its_help_and_exits_0(example, tmp_path):
    pytest.importorskip("stable_baselines3")  # every example trains with it (the sb3 extra)
    done = subprocess.run(
        [sys.executable, str(example), "--help"], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage:") and "--seed" in done.stdout and "(default: " in done.stdout
    assert list(tmp_path.iterdir()) == []  # --help trains nothing and writes nothing


@dataclasses.dataclass(frozen=True)
class _PerCent:
    """Settings with a per cent sign in their help."""

    share: float = dataclasses.field(default=0.03, metadata={"help": "a Burger uses 3 % of the box"})
    formatted: str = dataclasses.field(default="x", metadata={"help": "literal %(default)s and %s"})


def test_a_per_cent_sign_in_a_help_text_is_printed_as_written():
    # argparse formats every help string with %: unescaped, "3 %" crashed --help of train_sb3.py.
    parser = argparse.ArgumentParser(prog="example")
    add_options(parser, _PerCent)
    text = " ".join(parser.format_help().split())
    assert "a Burger uses 3 % of the box (default: 0.03)" in text
    assert "literal %(default)s and %s (default: x)" in text
