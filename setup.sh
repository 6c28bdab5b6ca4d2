#!/usr/bin/env bash
# Fresh machine: create .venv, install nhh_pin with its test tools, and run the main job.
set -euo pipefail
cd "$(dirname "$0")"
python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[test]"
.venv/bin/python scripts/gravity_comp.py
