"""What an output writer is: the :class:`Writer` record each module of fabrication/writers
defines, and the :class:`PrintJob` every writer writes from."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fabrication.threemf import PrintBody


@dataclass(frozen=True)
class PrintJob:
    """The print handoff, ready to write.

    bodies: [rigid panels, compliant creases] (fabrication.threemf.PrintBody: name, material,
    colour, pattern-frame mesh); placement: (3, 4) [R | t] pattern frame -> tray frame (mm);
    placed: per body (vertices on the tray (V, 3) mm, triangles (T, 3)), manifold once rounded
    to float32; metadata: the 3MF's metadata strings (application, design, fabrication, ...);
    options: the stage's FabricationOptions; facts: what writers record for the ticket, by
    writer name (the 3MF writer's lib3mf UUIDs and strict read-back).
    """

    bodies: list[PrintBody]
    placement: np.ndarray
    placed: list[tuple[np.ndarray, np.ndarray]]
    metadata: dict[str, str]
    options: object
    facts: dict = field(default_factory=dict)


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _no_summary(job: PrintJob, paths: list[Path]) -> str | None:
    return None


@dataclass(frozen=True)
class Writer:
    """One print-format output of the fabrication stage.

    name: its key in ticket.json's "files"; order: writers run by (order, name), a lower order
    first (the 3MF, whose strict read-back fails the stage, is 0); files(options): the names
    of the files it writes into the output folder; write(job, out_dir): writes them (atomically),
    returns their paths; ticket_entry(job, paths): its entry in ticket.json's "files";
    summary(job, paths): the log line the stage writes after it (with the time since the stage
    began appended), or None.
    """

    name: str
    files: Callable[[object], list[str]]
    write: Callable[[PrintJob, Path], list[Path]]
    ticket_entry: Callable[[PrintJob, list[Path]], object] = lambda job, paths: {p.name: sha256(p) for p in paths}
    summary: Callable[[PrintJob, list[Path]], str | None] = _no_summary
    order: int = 100
