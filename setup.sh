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
# "3.11 CPython /usr/bin/python3.11": the interpreter's version, implementation and base interpreter (if it runs
# in a venv, the one it was made from: venv --clear must not delete the interpreter it runs)
if ! found=$("$PYTHON" -c 'import platform, sys; print("%d.%d" % sys.version_info[:2], platform.python_implementation(), getattr(sys, "_base_executable", sys.executable))' 2>/dev/null); then
    echo "setup.sh: cannot run '$PYTHON'; set PYTHON to a CPython $want interpreter" >&2
    exit 2
fi
read -r have implementation base <<< "$found"
if [ "$implementation" != CPython ]; then
    echo "setup.sh: uv.lock was made and tested for CPython $want, but '$PYTHON' is $implementation" >&2
    exit 2
fi
if [ "$have" != "$want" ]; then
    echo "setup.sh: uv.lock was made and tested for CPython $want (.python-version), but '$PYTHON' is Python $have;" \
         "run with PYTHON=/path/to/python$want, or refresh the lock for $have (tools/refresh_lock.sh) and test it" >&2
    exit 2
fi
PYTHON=$base
if [ "$(uname -s)" != Linux ]; then
    echo "setup.sh: uv.lock was made for Linux ([tool.uv] environments in pyproject.toml), this is $(uname -s)" >&2
    exit 2
fi
"$PYTHON" -m venv --clear .venv || { echo "setup.sh: '$PYTHON' could not create .venv with pip (on Debian: apt-get install python3-venv)" >&2; exit 2; }
# bootstrap: the locked uv, checked against the hashes uv.lock records for it. The venv's own pip (the one its
# Python ships) does only this, from PyPI, ignoring the machine's pip configuration (files and PIP_* variables);
# then uv installs the locked pip with everything else.
.venv/bin/python tools/locked_requirement.py uv > .venv/uv-requirement.txt
PIP_CONFIG_FILE=/dev/null .venv/bin/python -m pip install --isolated --quiet --disable-pip-version-check --no-deps \
    --require-hashes --no-cache-dir -r .venv/uv-requirement.txt
# everything else, exactly as locked (--locked: refuse a lock that no longer matches pyproject.toml)
UV_PYTHON_DOWNLOADS=never .venv/bin/uv sync --quiet --locked --extra test --python .venv/bin/python
# OSQP's embedded solver of the box QP, generated and compiled into the cache (~/.cache/nhh_pin) if a C
# compiler is there; without one it says so and the library uses the Python OSQP
.venv/bin/python scripts/build_solver.py --n 4
.venv/bin/python scripts/gravity_comp.py
