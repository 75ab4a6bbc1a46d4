"""The hinge kinds: one module per kind in this package, each defining ``HINGE = HingeKind(...)``
(mechanics/hinges/base.py).  A new module file is all a new kind takes here (docs/extending.md;
the config schema's ``fabrication.hinge`` enum lists the names the config accepts).

    >>> hinge_kinds()
    ('full', 'membrane')
"""

from __future__ import annotations

import functools
import importlib
import pkgutil

from mechanics.hinges.base import CONTACT_CLEARANCE_MM, HingeKind
from pipeline.errors import InputError

__all__ = ["CONTACT_CLEARANCE_MM", "HingeKind", "hinge_kind", "hinge_kinds"]


@functools.cache
def _registry() -> dict[str, HingeKind]:
    out: dict[str, HingeKind] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_") or info.name == "base":
            continue
        kind = getattr(importlib.import_module(f"{__name__}.{info.name}"), "HINGE", None)
        if not isinstance(kind, HingeKind):
            raise TypeError(f"mechanics/hinges/{info.name}.py: expected a module-level HINGE = HingeKind(...)")
        if kind.name in out:
            raise TypeError(f"mechanics/hinges/{info.name}.py: hinge kind {kind.name!r} is defined twice")
        out[kind.name] = kind
    return dict(sorted(out.items()))


def hinge_kinds() -> tuple[str, ...]:
    """The registered kinds' names, sorted."""
    return tuple(_registry())


def hinge_kind(name: str) -> HingeKind:
    """The kind called ``name`` (the value of ``fabrication.hinge``); InputError for any other."""
    kinds = _registry()
    if not isinstance(name, str) or name not in kinds:
        raise InputError(f"fabrication.hinge: {name!r} is not accepted; expected one of {', '.join(kinds)}")
    return kinds[name]
