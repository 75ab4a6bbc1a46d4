"""Input kinds: what a case's input can be, one module each (``photos``, ``mesh``, ``point_cloud``).

Each module of this package defines ``INPUT = InputKind(...)``; :func:`input_kinds` finds them
(sorted by ``order``, then name), so a new kind is one new module.  Two levels, as the config has
them: the config key that names the source (``input.photos``, a folder; ``input.scan``, a file) and,
for a scan, what the file holds (a triangle mesh is sampled by area, a point cloud taken as it is).
A scan's kind is the first whose ``accepts`` takes the loaded geometry (trimesh's).
docs/extending.md shows how to add one.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from pipeline.errors import InputError


@dataclass(frozen=True)
class InputKind:
    """One input kind.

    name: registry name; label: what the reconstruction report calls it ("mesh", "point cloud",
    "photos"); source_key: the ``input`` key naming its source ("photos" or "scan"); order: where
    it is tried (lower first).  Scan kinds: ``accepts(geometry) -> bool`` and
    ``points(geometry, scale_to_mm, seed) -> (points (N, 3) file units, colors (N, 3) uint8 | None,
    normals (N, 3) | None)``.  Source kinds: ``reconstruct(source, stage_dir, inputs, board, options)
    -> report dict`` (the photos pipeline)."""

    name: str
    label: str
    source_key: str
    order: int = 100
    accepts: Callable[[Any], bool] | None = None
    points: Callable[[Any, float, int], tuple] | None = None
    reconstruct: Callable[..., dict] | None = None


@lru_cache(maxsize=1)
def _registry() -> tuple[InputKind, ...]:
    kinds = []
    for info in pkgutil.iter_modules(__path__):
        kind = getattr(importlib.import_module(f"{__name__}.{info.name}"), "INPUT", None)
        if isinstance(kind, InputKind):
            kinds.append(kind)
    return tuple(sorted(kinds, key=lambda k: (k.order, k.name)))


def input_kinds() -> tuple[str, ...]:
    """Names of the registered input kinds, in the order they are tried."""
    return tuple(k.name for k in _registry())


def input_kind(name: str) -> InputKind:
    for k in _registry():
        if k.name == name:
            return k
    raise InputError(f"input kind {name!r} is not known; expected one of {', '.join(input_kinds())}")


def source_kind(source_key: str) -> InputKind:
    """The kind that reconstructs a source named by ``input.<source_key>`` (photos)."""
    for k in _registry():
        if k.source_key == source_key and k.reconstruct is not None:
            return k
    raise InputError(f"input.{source_key}: no input kind reconstructs it; expected one of "
                     f"{', '.join(sorted({k.source_key for k in _registry()}))}")


def scan_kind(geometry) -> InputKind | None:
    """The first scan kind that accepts the loaded geometry, or None."""
    for k in _registry():
        if k.source_key == "scan" and k.accepts is not None and k.accepts(geometry):
            return k
    return None
