"""``stl``: one binary STL per material, panels_<rigid>.stl and creases_<compliant>.stl, the
bodies as placed on the tray (mm)."""

from __future__ import annotations

from pathlib import Path

from fabrication.writers.base import PrintJob, Writer
from pipeline.io import atomic_path


def names(options) -> list[str]:
    """[the rigid panels' STL, the compliant creases' STL], in the order of PrintJob.bodies."""
    return [f"panels_{options.materials['rigid'].name}.stl", f"creases_{options.materials['compliant'].name}.stl"]


def write_stl(path: Path, vertices_mm, triangles) -> None:
    import trimesh

    mesh = trimesh.Trimesh(vertices=vertices_mm, faces=triangles, process=False)
    data = mesh.export(file_type="stl")
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def _write(job: PrintJob, out_dir: Path) -> list[Path]:
    paths = [Path(out_dir) / n for n in names(job.options)]
    for path, (vertices, triangles) in zip(paths, job.placed):
        write_stl(path, vertices, triangles)
    return paths


WRITER = Writer(name="stl", order=10, files=names, write=_write)
