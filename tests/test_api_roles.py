"""The API pages' Griffe extension: docstrings' Sphinx roles become links to the objects' entries."""

from __future__ import annotations

import textwrap
from pathlib import Path

import griffe

ROOT = Path(__file__).resolve().parents[1]
EXTENSION = f"{ROOT / 'docs' / 'extensions' / 'sphinx_roles.py'}:SphinxRoles"


def _link(path: str, shown: str) -> str:
    return f'<autoref identifier="{path}" optional><code>{shown}</code></autoref>'


def _load(tmp_path: Path) -> griffe.Module:
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text('"""A package; see :mod:`pkg.b`."""\n')
    (pkg / "b.py").write_text(
        textwrap.dedent('''
        """Things."""


        def helper():
            """Helps :class:`Thing` (a name of this module)."""


        class Thing:
            """A thing; :meth:`run` runs it (a name of this class)."""

            def run(self):
                """Runs; see :meth:`Thing.run` and :attr:`~pkg.b.Thing.size`."""

            size = 1
        ''')
    )
    (pkg / "a.py").write_text(
        textwrap.dedent('''
        """Uses :class:`Thing` (imported) and :func:`~pkg.b.helper`."""

        import numpy as np

        from pkg.b import Thing


        def use():
            """Calls :func:`np.argsort`, :py:func:`pkg.b.helper`, :class:`~other.Thing` and :func:`nowhere`."""
        ''')
    )
    return griffe.load("pkg", search_paths=[tmp_path], extensions=griffe.load_extensions(EXTENSION))


def test_roles_resolve_from_where_the_docstring_is(tmp_path: Path) -> None:
    pkg = _load(tmp_path)
    assert pkg.docstring.value == f"A package; see {_link('pkg.b', 'pkg.b')}."
    b = pkg["b"]
    assert b["helper"].docstring.value == f"Helps {_link('pkg.b.Thing', 'Thing')} (a name of this module)."
    assert b["Thing"].docstring.value == f"A thing; {_link('pkg.b.Thing.run', 'run')} runs it (a name of this class)."
    assert b["Thing.run"].docstring.value == (
        f"Runs; see {_link('pkg.b.Thing.run', 'Thing.run')} and {_link('pkg.b.Thing.size', 'size')}."
    )
    a = pkg["a"]
    assert (
        a.docstring.value == f"Uses {_link('pkg.b.Thing', 'Thing')} (imported) and {_link('pkg.b.helper', 'helper')}."
    )


def test_outside_names_link_optionally_and_unknown_names_show_as_code(tmp_path: Path) -> None:
    use = _load(tmp_path)["a.use"]
    assert use.docstring.value == (
        f"Calls {_link('numpy.argsort', 'np.argsort')}, {_link('pkg.b.helper', 'pkg.b.helper')}, "
        f"{_link('other.Thing', 'Thing')} and `nowhere`."
    )
