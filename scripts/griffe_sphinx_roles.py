"""A Griffe extension for the docs site: the docstrings' Sphinx roles become cross-references.

The docstrings are numpydoc, written for Sphinx: ``:class:`~speechbandit.Beta```,
``:meth:`select```, ``:mod:`.ope```. mkdocstrings-python renders numpydoc sections but
leaves such roles as raw text. This extension (``extensions:`` in mkdocs.yml) rewrites
every role, once the package is loaded, into an autorefs cross-reference to the object's
full path, resolved as Sphinx would: absolute (``speechbandit.x.Y``), relative to the
module (``.ope``), or by name in the object's scope (its members, its class's, its
module's and what the module imports). ``~`` shortens the title to the last part, as in
Sphinx; ``func``/``meth`` titles get ``()``. The reference is *optional*: a target the site
does not render (a private helper, numpy's ``Generator``) shows as code, not as a broken
link, so no raw role and no warning remains.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(class|func|meth|attr|mod|data|exc|obj|const):`([^`]+)`")
_CALLABLE = ("func", "meth")


def _lookup(root: griffe.Module, path: str) -> Any:
    """The object at ``path`` below ``root`` (``root.name`` first), or None."""
    parts = path.split(".")
    if parts[0] != root.name:
        return None
    node: Any = root
    for part in parts[1:]:
        try:
            node = node.members[part]
        except (KeyError, AttributeError):
            return None
    return node


def _target(obj: Any, root: griffe.Module, name: str) -> str | None:
    """The full path of ``name`` as written in ``obj``'s docstring, if it can be found."""
    if name.startswith(root.name + "."):
        return name if _lookup(root, name) is not None else None
    module = obj if obj.is_module else obj.module
    if name.startswith("."):
        # One dot is the module's package (the package itself for an __init__ module).
        base = module if module.is_init_module else (module.parent or module)
        rest = name.lstrip(".")
        for _ in range(len(name) - len(rest) - 1):
            base = base.parent or base
        candidate = f"{base.path}.{rest}"
        return candidate if _lookup(root, candidate) is not None else None
    head, _, tail = name.partition(".")
    scopes = [obj]
    parent = obj.parent
    while parent is not None:
        scopes.append(parent)
        parent = parent.parent
    for scope in scopes:
        try:
            found = scope.resolve(head)
        except Exception:  # griffe raises NameResolutionError (and others) for unknown names
            continue
        candidate = found + (f".{tail}" if tail else "")
        if _lookup(root, candidate) is not None:
            return candidate
    candidate = f"{root.name}.{name}"
    return candidate if _lookup(root, candidate) is not None else None


def _rewrite(obj: Any, root: griffe.Module, text: str) -> str:
    def replace(match: re.Match[str]) -> str:
        role, body = match.group(1), match.group(2).strip()
        title = None
        if body.endswith(">") and "<" in body:  # :class:`the title <path>`
            title, _, body = body[:-1].partition("<")
            title = title.strip()
        short = body.startswith("~")
        name = body.lstrip("~!")
        if title is None:
            shown = name.rsplit(".", 1)[-1] if short else name.lstrip(".")
            title = shown + ("()" if role in _CALLABLE else "")
        code = f"<code>{html.escape(title)}</code>"
        target = None if body.startswith("!") else _target(obj, root, name)
        if target is None:
            return f"`{title}`"
        return f'<autoref identifier="{html.escape(target)}" optional>{code}</autoref>'

    return _ROLE.sub(replace, text)


def _walk(obj: Any) -> Any:
    yield obj
    for member in list(obj.members.values()):
        if member.is_alias:
            continue
        yield from _walk(member)


class SphinxRoles(griffe.Extension):
    """Rewrite the Sphinx roles of every docstring of the package into cross-references."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        """Once the whole package is loaded, so every name can be resolved."""
        for obj in _walk(pkg):
            docstring = obj.docstring
            if docstring is not None and ":" in docstring.value:
                docstring.value = _rewrite(obj, pkg, docstring.value)
