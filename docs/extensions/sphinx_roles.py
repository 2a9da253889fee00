"""A Griffe extension: the docstrings' Sphinx roles as cross-references on the API pages.

The docstrings name other objects the way Sphinx and ``help()`` readers expect,
``:func:`~spin_envs.kernels.grid.grid_for``` or ``:class:`BatchedWorld```; mkdocstrings
would print those roles as they are. This extension (``mkdocs.yml``: the python handler's
``extensions``) rewrites each into a link to the object's entry, resolving a short name the
way Python would from where the docstring is (the class, then the module and what it
imports; a dotted name found nowhere there is taken as a full path). A name that does not resolve, or an object that has no entry on the site (an
outside library), shows as code without a link. Only the site sees the rewrite; the source
keeps its roles.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

#: ``:role:`target``` and ``:role:`~target```, for the Python domain's roles (``py:`` optional).
ROLE = re.compile(r":(?:py:)?(?:func|class|meth|data|attr|mod|exc|obj|const|type):`(~?)([^`<>\s]+)`")


def target(obj: griffe.Object, name: str) -> str | None:
    """The full path ``name`` means in ``obj``'s docstring, or ``None`` when nothing there defines it.

    Args:
        obj: The object whose docstring holds the role.
        name: The role's target as written, without ``~`` (``"BatchedWorld"``, ``"motion.integrate"``,
            ``"spin_envs.world.BatchedWorld"``).
    """
    head, _, rest = name.partition(".")
    scope: griffe.Object | None = obj
    while scope is not None:
        member = scope.members.get(head)
        if member is not None:
            base = member.target_path if member.is_alias else member.path
            return f"{base}.{rest}" if rest else base
        scope = scope.parent
    # A dotted name nothing here defines is a full path (into this package or another one).
    return name if rest else None


def rewrite(obj: griffe.Object, text: str) -> str:
    """``text`` (a docstring of ``obj``) with every role replaced by a cross-reference or plain code."""

    def one(match: re.Match[str]) -> str:
        tilde, name = match.groups()
        shown = name.rsplit(".", 1)[-1] if tilde else name
        path = target(obj, name)
        code = f"<code>{html.escape(shown)}</code>"
        if path is None:
            return f"`{shown}`"
        # optional: an object without an entry on the site (an outside library) shows as code.
        return f'<autoref identifier="{html.escape(path)}" optional>{code}</autoref>'

    return ROLE.sub(one, text)


def _documented(obj: griffe.Object) -> list[griffe.Object]:
    found = [obj]
    for member in obj.members.values():
        if not member.is_alias:
            found.extend(_documented(member))  # type: ignore[arg-type]
    return found


class SphinxRoles(griffe.Extension):
    """Rewrites the roles of every docstring of a package once it is loaded."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        for obj in _documented(pkg):
            if obj.docstring is not None:
                obj.docstring.value = rewrite(obj, obj.docstring.value)
