"""Atomic file output and small readers/writers shared by all stages.

Outputs are written to a temporary name in the destination folder and renamed
into place only when complete, so a failed run never leaves a partial file.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any
from collections.abc import Iterator

import numpy as np

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    The temporary name keeps the final suffix (so libraries that pick a format
    from the extension still work).  On any exception the temporary file is
    removed and ``path`` is left untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix if suffix is None else suffix
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{suffix}", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600; give the result the permissions a plain open() would
        if tmp_path.exists():
            os.chmod(tmp_path, 0o666 & ~_UMASK)
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


# Keys of run facts (wall and CPU times) that vary between runs of the same input.  They
# belong in logs and report.json, never in an artefact that is compared byte for byte
# (ellipses.json, design.json, selected.json, the ticket, the 3MF's metadata).
RUN_FACT_KEYS = frozenset({"runtime_s", "timing_s", "timings_s", "stage_runtime_s", "runtime_to_3mf_s"})


def without_run_facts(data: Any) -> Any:
    """A copy of ``data`` (nested dicts/lists) without the keys in :data:`RUN_FACT_KEYS`."""
    if isinstance(data, dict):
        return {k: without_run_facts(v) for k, v in data.items() if k not in RUN_FACT_KEYS}
    if isinstance(data, list):
        return [without_run_facts(v) for v in data]
    return data


def write_json(path: str | os.PathLike, data: Any, indent: int = 2) -> None:
    """Write ``data`` as JSON atomically (NumPy arrays and scalars allowed)."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=indent, default=_json_default, sort_keys=False) + "\n")


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write a text file atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def read_json(path: str | os.PathLike) -> Any:
    """Read a JSON file; a missing or malformed file raises InputError naming it."""
    from pipeline.errors import InputError

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None


def write_points_ply(path: str | os.PathLike, points_mm: np.ndarray, colors: np.ndarray | None = None,
                     normals: np.ndarray | None = None) -> None:
    """Write a binary little-endian PLY point cloud atomically.

    points_mm: (N, 3) float, millimetres.  colors: (N, 3) uint8 or float in [0, 1].
    normals: (N, 3) float.  Written by hand-free NumPy record arrays so the output
    is byte-identical for identical input.
    """
    points_mm = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if normals is not None:
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    rec = np.empty(len(points_mm), dtype=fields)
    rec["x"], rec["y"], rec["z"] = points_mm.T
    if normals is not None:
        n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        rec["nx"], rec["ny"], rec["nz"] = n.T
    if colors is not None:
        c = np.asarray(colors)
        if c.dtype != np.uint8:
            c = np.clip(np.round(c * 255.0), 0, 255).astype(np.uint8)
        rec["red"], rec["green"], rec["blue"] = c.reshape(-1, 3).T
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(rec)}"]
    names = {"<f4": "float", "u1": "uchar"}
    header += [f"property {names[t]} {n}" for n, t in fields]
    header += ["end_header"]
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(("\n".join(header) + "\n").encode("ascii"))
            fh.write(rec.tobytes())


# PLY scalar types (both spellings of the format) -> little-endian NumPy types
_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "<i2", "int16": "<i2",
              "ushort": "<u2", "uint16": "<u2", "int": "<i4", "int32": "<i4", "uint": "<u4", "uint32": "<u4",
              "float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8"}
_PLY_HEADER_MAX_BYTES = 1 << 16


def _read_binary_vertex_ply(path: Path) -> dict[str, np.ndarray] | None:
    """The common case of read_points_ply without Open3D: a binary little-endian PLY whose only
    element is ``vertex`` with scalar properties x, y, z (and optionally red, green, blue as uchar
    and nx, ny, nz), as write_points_ply and COLMAP write them.  Returns None for anything else
    (ASCII, big-endian, faces, list properties, float colours), which Open3D reads instead.
    Importing Open3D costs about a second, and every sweep shard reads a cloud."""
    with open(path, "rb") as fh:
        head = fh.read(_PLY_HEADER_MAX_BYTES)
    end = head.find(b"end_header\n")
    if not head.startswith(b"ply\n") or end < 0:
        return None
    lines = head[:end].decode("ascii", errors="replace").splitlines()[1:]
    fields, count, fmt_ok, other = [], None, False, False
    for line in lines:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt_ok = words[1:] == ["binary_little_endian", "1.0"]
        elif words[0] == "element":
            if count is not None or words[1] != "vertex" or len(words) != 3:
                other = True
            else:
                count = int(words[2])
        elif words[0] == "property" and len(words) == 3 and words[1] in _PLY_TYPES:
            fields.append((words[2], _PLY_TYPES[words[1]]))
        else:
            other = True
    names = [f for f, _ in fields]
    if not fmt_ok or other or count is None or not {"x", "y", "z"} <= set(names) or len(set(names)) != len(names):
        return None
    dtype = np.dtype(fields)
    body_start = end + len(b"end_header\n")
    data = np.fromfile(path, dtype=dtype, count=count, offset=body_start)
    if len(data) != count:
        return None                         # truncated: Open3D's reader says what it can
    out = {"points": np.column_stack([data["x"], data["y"], data["z"]]).astype(np.float64)}
    if {"red", "green", "blue"} <= set(names):
        if any(dtype[c] != np.uint8 for c in ("red", "green", "blue")):
            return None
        out["colors"] = np.column_stack([data["red"], data["green"], data["blue"]])
    if {"nx", "ny", "nz"} <= set(names):
        out["normals"] = np.column_stack([data["nx"], data["ny"], data["nz"]]).astype(np.float64)
    return out


def read_points_ply(path: str | os.PathLike, allow_empty: bool = False) -> dict[str, np.ndarray]:
    """Read a PLY point cloud (any PLY Open3D reads) → {"points": (N,3) mm, "colors"?: (N,3) uint8,
    "normals"?: (N,3)}.

    Binary little-endian vertex-only PLYs (what this project and COLMAP write) are read with NumPy
    (:func:`_read_binary_vertex_ply`, the same values Open3D gives), every other PLY with Open3D.
    Raises InputError naming the file when it is missing, unreadable or (unless allow_empty: then
    points (0, 3), as the crop's thumb.ply without a thumb) empty.
    """
    from pipeline.errors import InputError

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    try:
        out = _read_binary_vertex_ply(path)
    except (OSError, ValueError, TypeError, UnicodeError):
        out = None                          # an odd header: Open3D's reader decides
    if out is None:
        import open3d as o3d

        cloud = o3d.io.read_point_cloud(str(path))
        out = {"points": np.asarray(cloud.points, dtype=np.float64).reshape(-1, 3)}
        if cloud.has_colors():
            out["colors"] = np.clip(np.round(np.asarray(cloud.colors) * 255), 0, 255).astype(np.uint8)
        if cloud.has_normals():
            out["normals"] = np.asarray(cloud.normals, dtype=np.float64)
    if len(out["points"]) == 0 and not allow_empty:
        raise InputError(f"{path}: no points could be read (expected a PLY point cloud)")
    return out
