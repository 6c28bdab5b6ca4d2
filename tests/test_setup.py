"""The reproducible set-up: setup.sh refuses what the lock was not made for, bootstraps the locked uv, and the
environment the tests run in is the locked one."""

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _lock():
    with (ROOT / "uv.lock").open("rb") as f:
        return tomllib.load(f)


def test_setup_refuses_a_python_the_lock_was_not_made_for(tmp_path):
    want = (ROOT / ".python-version").read_text().strip()
    major, minor = (int(x) for x in want.split("."))
    fake = tmp_path / "python"  # an interpreter that answers setup.sh's question as another one would
    fake.write_text(f"#!/bin/sh\necho {major}.{minor + 1} CPython /usr/bin/python{major}.{minor + 1}\n")
    fake.chmod(0o755)
    res = subprocess.run(["bash", str(ROOT / "setup.sh")], env={**os.environ, "PYTHON": str(fake)},
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert f"uv.lock was made and tested for CPython {want} (.python-version), but '{fake}' is Python " \
           f"{major}.{minor + 1}" in res.stderr
    fake.write_text(f"#!/bin/sh\necho {want} PyPy /usr/bin/pypy3\n")
    res = subprocess.run(["bash", str(ROOT / "setup.sh")], env={**os.environ, "PYTHON": str(fake)},
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and f"CPython {want}, but '{fake}' is PyPy" in res.stderr
    missing = subprocess.run(["bash", str(ROOT / "setup.sh")], env={**os.environ, "PYTHON": str(tmp_path / "none")},
                             capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and "cannot run" in missing.stderr


def test_the_lock_is_for_the_python_and_platform_setup_checks():
    want = (ROOT / ".python-version").read_text().strip()
    assert f"{sys.version_info[0]}.{sys.version_info[1]}" == want  # the suite runs on the locked Python
    environments = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["uv"]["environments"]
    assert environments == [f"python_full_version >= '{want}' and python_full_version < "
                            f"'{want.split('.')[0]}.{int(want.split('.')[1]) + 1}' and sys_platform == 'linux'"]


def test_the_bootstrap_requirement_is_the_locked_uv_with_its_hashes():
    res = subprocess.run([sys.executable, str(ROOT / "tools" / "locked_requirement.py"), "uv"], capture_output=True,
                         text=True, check=True)
    (uv,) = [p for p in _lock()["package"] if p["name"] == "uv"]
    line = res.stdout.strip()
    assert line.startswith(f"uv=={uv['version']} --hash=sha256:")
    assert sorted(h.split("=", 1)[1] for h in line.split()[1:]) == sorted(w["hash"] for w in uv["wheels"])
    bad = subprocess.run([sys.executable, str(ROOT / "tools" / "locked_requirement.py"), "no-such-package"],
                         capture_output=True, text=True)
    assert bad.returncode != 0 and "expected one locked version of 'no-such-package'" in bad.stderr


def test_the_build_back_end_is_pinned_for_the_isolated_build():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    (pin,) = project["tool"]["uv"]["build-constraint-dependencies"]
    assert pin.startswith("setuptools==")
    assert {"name": "setuptools", "specifier": pin.removeprefix("setuptools")} in _lock()["manifest"]["build-constraints"]
    assert project["project"]["license"] == "BSD-3-Clause" and project["project"]["license-files"] == ["LICENSE"]


@pytest.mark.skipif(not (ROOT / ".venv" / "bin" / "uv").exists() or Path(sys.prefix).resolve() != (ROOT / ".venv").resolve(),
                    reason="not running in the .venv that setup.sh made")
def test_the_environment_is_exactly_the_lock():
    uv = shutil.which("uv", path=str(ROOT / ".venv" / "bin"))
    res = subprocess.run([uv, "sync", "--locked", "--extra", "test", "--check", "--python", sys.executable],
                         cwd=ROOT, capture_output=True, text=True, env={**os.environ, "UV_PYTHON_DOWNLOADS": "never",
                                                                        "UV_OFFLINE": "1"}, timeout=120)
    assert res.returncode == 0, res.stderr
