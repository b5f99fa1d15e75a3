#!/usr/bin/env bash
# The main job in one command: set up a virtual environment (first time only), then run a small
# Table 1 comparison with the physics check on a bundled world and point at the report.
# Extra arguments go to 'iqlsim compare' (e.g. --runs 30 --world two_walls mixed_obstacles).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
step() { echo "main.sh: $*" >&2; }
# (Re)install when the environment is new or pyproject.toml changed since the last install.
if [ ! -x .venv/bin/iqlsim ] || [ pyproject.toml -nt .venv/.installed ]; then
    if [ ! -x .venv/bin/python ]; then
        step "[1/4] creating the virtual environment .venv with $("$PYTHON" --version 2>&1)"
        "$PYTHON" -m venv .venv
    fi
    step "[2/4] installing iqlsim and its test tools into .venv (first run only: about 2 minutes; pip lists each package)"
    .venv/bin/python -m pip install --quiet --upgrade pip
    # pip's "Collecting" lines show what it is fetching; its errors (stderr) pass unfiltered, and
    # with pipefail a failed install stops the script.
    .venv/bin/python -m pip install --progress-bar off -e ".[test]" | { grep --line-buffered -E '^(Collecting|Successfully)' || true; }
    step "[3/4] compiling the planner's numba kernels into their cache (once: about 7 s)"
    .venv/bin/python -m iqlsim.planner.precompile
    touch .venv/.installed
fi
out=${IQLSIM_OUT:-runs/main}
# The main job's choices, each unless the extra arguments give it (a list option may be given once).
defaults=()
[[ " $* " == *" --world "* ]] || defaults+=(--world two_walls)
[[ " $* " == *" --protocols "* ]] || defaults+=(--protocols anneal,paper)
[[ " $* " == *" --robot "* || " $* " == *" --robots "* ]] || defaults+=(--robot burger)
step "[4/4] the main job: iqlsim compare ${defaults[*]} --runs 10 --simulate --out $out $* (a few minutes; progress below)"
.venv/bin/iqlsim compare "${defaults[@]}" --runs 10 --simulate --out "$out" "$@"
echo "report: $out/report.md"
if [[ " $* " != *" --runs "* ]]; then
    echo "note: 10 runs per planner here; the README's tables come from 30 runs (docs/results), so a verdict"
    echo "      that needs the larger sample can read 'not shown' here (add --runs 30 for the README's runs)"
fi
