"""The documentation site: its examples print what the pages show, every public object has a docstring,
and the built site renders in a real browser (the API page of ``torques_for_wrench``)."""

import contextlib
import io
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from nhh_pin.viz import screenshot

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [DOCS / "getting-started.md", *sorted((DOCS / "tutorials").glob("*.md"))]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
#: the packages of the API reference (docs/api/*.md)
PACKAGES = ["nhh_pin.model", "nhh_pin.kinematics", "nhh_pin.closed_chain", "nhh_pin.control", "nhh_pin.hardware",
            "nhh_pin.analysis", "nhh_pin.teleop", "nhh_pin.cli", "nhh_pin.viz", "nhh_pin.errors"]


def _examples(page: Path) -> list[tuple[str, str | None]]:
    """The page's Python blocks, each with the ``text`` block right after it (its printed output), if any."""
    text = page.read_text()
    out = []
    for m in re.finditer(r"```python\n(.*?)```\n", text, flags=re.S):
        after = re.match(r"\s*```text\n(.*?)```", text[m.end():], flags=re.S)
        out.append((m.group(1), after.group(1) if after else None))
    return out


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_examples_print_what_the_page_shows(page, tmp_path, monkeypatch):
    examples = _examples(page)
    assert examples, f"{page.name} has no Python example"
    monkeypatch.chdir(tmp_path)  # an example that writes files writes them here
    namespace: dict = {}
    for code, shown in examples:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            exec(compile(code, str(page), "exec"), namespace)  # noqa: S102 - the page's own example
        if shown is not None:
            assert buf.getvalue().rstrip() == shown.rstrip(), f"{page.name}: the output block differs"


def test_every_public_object_of_the_api_reference_has_a_docstring():
    griffe = pytest.importorskip("griffe")
    missing = []
    for name in PACKAGES:
        pkg = griffe.load(name, search_paths=[str(ROOT)], resolve_aliases=False)
        stack = [pkg]
        while stack:
            obj = stack.pop()
            if obj.is_alias or obj.name.startswith("_") and obj.name != "__init__":
                continue
            if (obj.is_module or obj.is_class or obj.is_function) and obj.name != "__init__" and not obj.docstring:
                missing.append(obj.path)
            if obj.is_module or obj.is_class:
                stack.extend(obj.members.values())
    assert not missing, f"public objects without a docstring: {missing}"


def _dom(html: Path, timeout: float = 60.0) -> str:
    """The page's DOM after its scripts ran (headless Chromium, stopped by PID)."""
    with contextlib.ExitStack() as stack:
        profile = stack.enter_context(__import__("tempfile").TemporaryDirectory())
        proc = subprocess.Popen([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={profile}",
                                 "--no-first-run", "--disable-background-networking", "--virtual-time-budget=5000",
                                 "--dump-dom", html.resolve().as_uri()],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            out, _ = proc.communicate(timeout=timeout)
        finally:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return out.decode(errors="replace")


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium installed (Debian: apt-get install chromium; .ci/run "
                                             "installs it)")
def test_the_site_builds_strict_and_the_api_page_of_torques_for_wrench_renders(tmp_path):
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    build = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "-d", str(site)], cwd=ROOT,
                           capture_output=True, text=True, timeout=300, env=env)
    assert build.returncode == 0, build.stderr
    page = site / "api" / "control.html"
    assert page.is_file()

    dom = _dom(page)
    anchor = 'id="nhh_pin.control.wrench.torques_for_wrench"'
    assert anchor in dom, "no heading of torques_for_wrench"
    text = re.sub(r"<[^>]+>", " ", dom)
    text = re.sub(r"\s+", " ", text)
    assert "nhh_pin.control.wrench.torques_for_wrench" in text
    assert "Motor torques (4,) [N m]" in text  # the docstring's summary, rendered
    assert "LOCAL_WORLD_ALIGNED" in text and "Parameters" in text
    assert ":class:" not in text and ":func:" not in text  # Sphinx roles became links

    img = imread(screenshot(page, tmp_path / "control.png", size=(1200, 900)))[..., :3]
    assert img.shape[:2] == (900, 1200)
    not_white = np.any(img < 0.9, axis=-1)
    assert not_white.mean() > 0.03, "blank page"
    header = img[5:40, 300:900]  # Material's header bar, indigo (63, 81, 181)
    assert np.allclose(header.mean(axis=(0, 1)), np.array([63, 81, 181]) / 255, atol=0.08), header.mean(axis=(0, 1))
    body = img[300:700, 20:940]  # the function's heading and signature: dark text on a light page
    assert (np.max(body, axis=-1) < 0.35).mean() > 0.005, "no text where torques_for_wrench's entry starts"
