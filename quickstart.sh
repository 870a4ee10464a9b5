#!/usr/bin/env bash
# One command: set up a venv (first time only) and run the main job (learn -> export -> apply, minutes).
set -euo pipefail
cd "$(dirname "$0")"
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check -e ".[dev]"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
exec .venv/bin/icl-gym quickstart --out runs/quickstart --overwrite --require-safe-filter "$@"
