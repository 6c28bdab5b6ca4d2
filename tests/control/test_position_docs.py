"""docs/position_control.md: its example prints what the page shows (as tests/test_docs_site.py does for the tutorials)."""

import contextlib
import io
import re
from pathlib import Path

PAGE = Path(__file__).resolve().parents[2] / "docs" / "position_control.md"


def test_the_page_example_prints_what_it_shows(tmp_path, monkeypatch):
    text = PAGE.read_text()
    blocks = list(re.finditer(r"```python\n(.*?)```\n\s*```text\n(.*?)```", text, flags=re.S))
    assert blocks, "the page has no example with its output"
    monkeypatch.chdir(tmp_path)
    for m in blocks:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            exec(compile(m.group(1), str(PAGE), "exec"), {})  # noqa: S102 - the page's own example
        assert buf.getvalue().rstrip() == m.group(2).rstrip()
