"""The print-format writers of the fabrication stage: one module per format in this package,
each defining ``WRITER = Writer(...)`` (fabrication/writers/base.py).  A new module file is all a
new format takes (docs/extending.md); fabrication.stage.run_fabrication runs them all, by
(order, name): the 3MF first, then the STLs.  The ticket and the renders are not print formats
and stay in fabrication/stage.py.
"""

from __future__ import annotations

import functools
import importlib
import pkgutil

from fabrication.writers.base import PrintJob, Writer

__all__ = ["PrintJob", "Writer", "writer", "writers"]


@functools.cache
def writers() -> tuple[Writer, ...]:
    """The registered writers, in the order the stage runs them."""
    found: dict[str, Writer] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_") or info.name == "base":
            continue
        w = getattr(importlib.import_module(f"{__name__}.{info.name}"), "WRITER", None)
        if not isinstance(w, Writer):
            raise TypeError(f"fabrication/writers/{info.name}.py: expected a module-level WRITER = Writer(...)")
        if w.name in found:
            raise TypeError(f"fabrication/writers/{info.name}.py: writer {w.name!r} is defined twice")
        found[w.name] = w
    return tuple(sorted(found.values(), key=lambda w: (w.order, w.name)))


def writer(name: str) -> Writer:
    """The writer called ``name`` ("3mf", "stl"); KeyError for any other."""
    for w in writers():
        if w.name == name:
            return w
    raise KeyError(f"no output writer {name!r}; registered: {', '.join(w.name for w in writers())}")
