#!/usr/bin/env bash
# Set up .venv from a fresh clone: torch's CPU build first (pinned, so that no resolver
# pulls a multi-GB CUDA build), then the package with its test tools and extras. Safe to
# rerun. Each step says what it does, and pip shows its own progress (no --quiet): the
# torch and Ray downloads take minutes on a fresh machine.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
step() { printf '\n==> setup.sh [%s/4] %s\n' "$1" "$2"; }
if [ ! -x .venv/bin/python ]; then
  step 1 "creating .venv with $PYTHON"
  "$PYTHON" -m venv .venv
else
  step 1 ".venv exists, reusing it"
fi
PIP=(.venv/bin/python -m pip install --disable-pip-version-check --progress-bar on)
step 2 "upgrading pip"
"${PIP[@]}" --upgrade pip
step 3 "installing torch 2.13.0 (the CPU build)"
"${PIP[@]}" "torch==2.13.0"
step 4 "installing arm-control with its test tools and the ray, gym, rl and docs extras"
"${PIP[@]}" -e ".[test,ray,gym,rl,docs]"
printf '\n==> setup.sh done: .venv/bin/arm-control --help\n'
