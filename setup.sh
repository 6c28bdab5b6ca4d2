#!/usr/bin/env bash
# Fresh machine: create .venv with the locked versions of everything (uv.lock), then run the main job.
#
# The lock pins every package, pip and uv themselves included, with their hashes; the build back-end
# (setuptools) is pinned by [tool.uv] build-constraint-dependencies, which uv applies inside its
# isolated build environment. Refresh the lock with `bash tools/refresh_lock.sh` (README, Set-up).
set -euo pipefail
cd "$(dirname "$0")"
PYTHON=${PYTHON:-python3}
want=$(tr -d '[:space:]' < .python-version)
if ! have=$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null); then
    echo "setup.sh: cannot run '$PYTHON'; set PYTHON to a CPython $want interpreter" >&2
    exit 2
fi
if [ "$have" != "$want" ]; then
    echo "setup.sh: uv.lock was made and tested for CPython $want (.python-version), but '$PYTHON' is Python $have;" \
         "run with PYTHON=/path/to/python$want, or refresh the lock for $have (tools/refresh_lock.sh) and test it" >&2
    exit 2
fi
if [ "$(uname -s)" != Linux ]; then
    echo "setup.sh: uv.lock was made for Linux ([tool.uv] environments in pyproject.toml), this is $(uname -s)" >&2
    exit 2
fi
"$PYTHON" -m venv --clear .venv || { echo "setup.sh: '$PYTHON' could not create .venv with pip (on Debian: apt-get install python3-venv)" >&2; exit 2; }
# bootstrap: the locked uv, checked against the hashes uv.lock records for it (the venv's own pip does only this)
.venv/bin/python tools/locked_requirement.py uv > .venv/uv-requirement.txt
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --require-hashes \
    -r .venv/uv-requirement.txt
# everything else, exactly as locked (--locked: refuse a lock that no longer matches pyproject.toml)
UV_PYTHON_DOWNLOADS=never .venv/bin/uv sync --quiet --locked --extra test --python .venv/bin/python
.venv/bin/python scripts/gravity_comp.py
