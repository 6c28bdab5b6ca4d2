#!/usr/bin/env bash
# Refresh uv.lock: the newest release of every dependency, of pip and uv, and of the build back-end
# (setuptools, pinned in pyproject.toml's [tool.uv] build-constraint-dependencies). Then re-install and
# test: `bash setup.sh && .venv/bin/python -m pytest -q` (or `bash .ci/run`) before committing the lock.
set -euo pipefail
cd "$(dirname "$0")/.."
uv=.venv/bin/uv
[ -x "$uv" ] || { echo "refresh_lock.sh: run setup.sh first (it installs the locked uv into .venv)" >&2; exit 2; }
newest=$(echo setuptools | "$uv" pip compile - --quiet --no-header --no-annotate --python .venv/bin/python)
sed -i -E "s/build-constraint-dependencies = \[\"setuptools==[^\"]*\"\]/build-constraint-dependencies = [\"$newest\"]/" \
    pyproject.toml
grep -q "build-constraint-dependencies = \[\"$newest\"\]" pyproject.toml \
    || { echo "refresh_lock.sh: could not pin $newest in pyproject.toml" >&2; exit 1; }
UV_PYTHON_DOWNLOADS=never "$uv" lock --upgrade --python .venv/bin/python
echo "build back-end: $newest; lock: $(grep -c '^\[\[package\]\]' uv.lock) packages (git diff uv.lock pyproject.toml)"
