"""Griffe extension of the documentation site: Sphinx cross-reference roles as links.

The docstrings are numpy style and name other objects with Sphinx roles (``:class:`~nhh_pin.Device```,
``:meth:`pose```, ...), which mkdocstrings would print as they are. This extension rewrites each role,
once the package is loaded, into an optional autorefs link: a link where the target is rendered on
the site, plain code where it is not (an external name such as ``numpy.ndarray``). Relative names are
resolved in the scope of the object that carries the docstring.

Used by ``mkdocs.yml`` (``extensions:`` of the Python handler); not part of the library.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(class|func|meth|mod|attr|data|exc|obj|const):`(?P<text>[^`]+)`")


def _target(obj: griffe.Object, name: str) -> str:
    """The full path of ``name`` seen from ``obj`` (as written when it cannot be resolved)."""
    if name.startswith("nhh_pin"):
        return name
    head, _, rest = name.partition(".")
    scope: griffe.Object | None = obj
    while scope is not None:
        try:
            path = scope.resolve(head)
        except (griffe.NameResolutionError, AttributeError):
            scope = scope.parent
            continue
        return f"{path}.{rest}" if rest else path
    return name


def _rewrite(obj: griffe.Object, text: str) -> str:
    def link(match: re.Match[str]) -> str:
        raw = match["text"].strip()
        explicit = re.fullmatch(r"(?P<title>.*?)\s*<(?P<name>[^>]+)>", raw)  # :class:`title <target>`
        if explicit:
            title, name = explicit["title"], explicit["name"]
        else:
            name = raw.lstrip("~.")
            title = name.rsplit(".", 1)[-1] if raw.startswith("~") else name
        target = _target(obj, name.lstrip("~."))
        return (f'<autoref identifier="{html.escape(target)}" optional hover>'
                f"<code>{html.escape(title)}</code></autoref>")

    return _ROLE.sub(link, text)


class SphinxRoles(griffe.Extension):
    """Rewrite the Sphinx roles of every docstring of a loaded package into optional autorefs links."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        """Walk the package once it is loaded (its members and their imports are known)."""
        seen: set[int] = set()
        stack: list[griffe.Object] = [pkg]
        while stack:
            obj = stack.pop()
            if id(obj) in seen:
                continue
            seen.add(id(obj))
            if obj.docstring is not None:
                obj.docstring.value = _rewrite(obj, obj.docstring.value)
            stack.extend(m for m in obj.members.values() if not m.is_alias)
