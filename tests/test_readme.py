"""The README's Python examples run as written and print what the README shows after them."""

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks(section: str) -> list[str]:
    text = README.read_text()
    start = text.index(f"## {section}")
    end = text.find("\n## ", start + 1)
    return re.findall(r"```python\n(.*?)```", text[start:end if end > 0 else None], flags=re.S)


def _shown_output(section: str) -> list[str | None]:
    """For each Python block of ``section``: the plain block right after it (its output), if any."""
    text = README.read_text()
    start = text.index(f"## {section}")
    end = text.find("\n## ", start + 1)
    part = text[start:end if end > 0 else None]
    shown = []
    for m in re.finditer(r"```python\n.*?```\n", part, flags=re.S):
        after = re.match(r"\s*```\n(.*?)```", part[m.end():], flags=re.S)
        shown.append(after.group(1) if after else None)
    return shown


def test_quick_start_runs(tmp_path, monkeypatch):
    blocks = _python_blocks("Quick start")
    assert blocks
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for code, shown in zip(blocks, _shown_output("Quick start"), strict=True):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            exec(compile(code, "README Quick start", "exec"), namespace)  # noqa: S102 - the README's own example
        if shown is not None:
            assert buf.getvalue().rstrip() == shown.rstrip(), "the Quick start's output block differs"
    assert namespace["tau"].shape == (4,)
    assert namespace["loop"].status == "exact"


def test_haptic_loop_example_runs():
    """The haptic-loop section's example: homing through the driver protocol, then 1000 cycles."""
    blocks = _python_blocks("The haptic loop")
    assert blocks
    namespace: dict = {}
    exec(compile(blocks[0], "README haptic loop", "exec"), namespace)  # noqa: S102 - the README's own example
    loop = namespace["loop"]
    assert loop.status == "exact" and not loop.events
    assert namespace["tau_motor"].shape == (4,)
