"""The README's Python examples run as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks(section: str) -> list[str]:
    text = README.read_text()
    start = text.index(f"## {section}")
    end = text.find("\n## ", start + 1)
    return re.findall(r"```python\n(.*?)```", text[start:end if end > 0 else None], flags=re.S)


def test_quick_start_runs():
    blocks = _python_blocks("Quick start")
    assert blocks
    namespace: dict = {}
    for code in blocks:
        exec(compile(code, "README Quick start", "exec"), namespace)  # noqa: S102 - the README's own example
    assert namespace["tau"].shape == (4,)


def test_haptic_loop_example_runs():
    """The haptic-loop section's example: homing through the driver protocol, then 1000 cycles."""
    blocks = _python_blocks("The haptic loop")
    assert blocks
    namespace: dict = {}
    exec(compile(blocks[0], "README haptic loop", "exec"), namespace)  # noqa: S102 - the README's own example
    loop = namespace["loop"]
    assert loop.status == "exact" and not loop.events
    assert namespace["tau_motor"].shape == (4,)
