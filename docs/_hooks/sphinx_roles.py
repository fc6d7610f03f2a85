"""Griffe extension: Sphinx cross-reference roles in docstrings shown as code.

The package's docstrings (NumPy style) name other objects the Sphinx way,
``:class:`~bellmanrl.mdp.TabularMDP```; mkdocstrings does not read roles, so without this they
would print as ``:class:~bellmanrl.mdp.TabularMDP``. Each role becomes inline code of the
name a reader of Sphinx output would see: the last component after ``~``, else the whole target.
"""

from __future__ import annotations

import re

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|obj|exc|const):`(~?)([^`<]+?)(?:\s*<([^>]+)>)?`")


def plain_roles(text: str) -> str:
    """``:class:`~a.b.C``` -> ```C```; ``:func:`a.f``` -> ```a.f```; ``:meth:`title <a.b>``` -> ```title```."""
    def shown(m: re.Match) -> str:
        tilde, target, _explicit = m.groups()
        name = target.strip()
        return f"`{name.rsplit('.', 1)[-1] if tilde else name}`"

    return _ROLE.sub(shown, text)


class SphinxRoles(griffe.Extension):
    """Rewrite every docstring's roles once it is loaded."""

    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = plain_roles(obj.docstring.value)
