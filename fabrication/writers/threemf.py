"""``3mf``: orthosis.3mf, both bodies in one multi-material 3MF (fabrication/threemf.py, lib3mf),
read back strictly before it reaches its name (a failure raises ThreeMFError)."""

from __future__ import annotations

from pathlib import Path

from fabrication.threemf import check_3mf, write_3mf
from fabrication.writers.base import PrintJob, Writer, sha256
from pipeline.io import atomic_path

NAME = "orthosis.3mf"


def _write(job: PrintJob, out_dir: Path) -> list[Path]:
    path = Path(out_dir) / NAME
    with atomic_path(path) as tmp:       # a 3MF failing its read-back never reaches path
        written = write_3mf(tmp, job.bodies, job.placement, job.metadata)
        readback = check_3mf(tmp, job.bodies, job.placement, job.options.printer.tray_mm)
    job.facts["3mf"] = {"written": written, "readback": readback}
    return [path]


WRITER = Writer(
    name="3mf",
    order=0,
    files=lambda options: [NAME],
    write=_write,
    ticket_entry=lambda job, paths: {"name": paths[0].name, "sha256": sha256(paths[0]), **job.facts["3mf"]["written"]},
    summary=lambda job, paths: (f"3MF {paths[0]} written and read back (strict, "
                                f"{job.facts['3mf']['readback']['warnings']} warnings)"),
)
