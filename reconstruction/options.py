"""Option dataclasses of the reconstruct and crop stages (config sections input, reconstruction, crop).

Each ``from_dict`` fills the defaults of ``pipeline/schemas/config.schema.yaml``
and rejects unknown keys and bad values with a one-line InputError naming the
key, so a stage run by hand validates like one run by the workflow.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.errors import InputError
from pipeline.options import check_keys as _check_keys


def _enum(section: str, key: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected one of {', '.join(allowed)}")
    return value


def _number(section: str, key: str, value: Any, minimum: float | None = None, exclusive: bool = False,
            integer: bool = False) -> float | int:
    ok_type = isinstance(value, (int, np.integer)) if integer else isinstance(value, (int, float, np.number))
    if isinstance(value, bool) or not ok_type:
        kind = "an integer" if integer else "a number"
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected {kind}")
    if minimum is not None and (value <= minimum if exclusive else value < minimum):
        rel = ">" if exclusive else ">="
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected a value {rel} {minimum}")
    return int(value) if integer else float(value)


@dataclass(frozen=True)
class InputOptions:
    """Config section ``input``: photos folder or scan file."""

    photos: str | None = None
    scan: str | None = None
    scan_units: str = "mm"
    align: str = "keep"
    focal_length_px: float | None = None     # of the photos as given (before any downscaling)
    max_image_size_px: int = 1024

    @classmethod
    def from_dict(cls, d: dict | None) -> "InputOptions":
        d = _check_keys("input", d, cls)
        o = cls(**d)
        _enum("input", "scan_units", o.scan_units, ("mm", "m"))
        _enum("input", "align", o.align, ("keep", "auto"))
        if o.focal_length_px is not None:
            _number("input", "focal_length_px", o.focal_length_px, 0, exclusive=True)
        _number("input", "max_image_size_px", o.max_image_size_px, 256, integer=True)
        if (o.photos is None) == (o.scan is None):
            raise InputError("input: exactly one of input.photos and input.scan must be set; "
                             f"got photos={o.photos!r}, scan={o.scan!r}")
        return o


@dataclass(frozen=True)
class ReconstructionOptions:
    """Config section ``reconstruction``."""

    matcher: str = "auto"                 # auto | board | exhaustive | sequential
    dense: str = "auto"                   # auto | cpu | cuda
    max_board_residual_mm: float = 2.0
    min_board_images: int = 3
    camera_model: str = "SIMPLE_RADIAL"   # COLMAP camera model shared by photos of one size
    max_num_features: int = 4096          # SIFT features per image
    dense_max_image_size_px: int = 1024   # longest side of the depth maps (CPU path)
    seed: int = 0                         # RANSAC / mapper seed
    num_threads: int = -1                 # -1: all cores

    @classmethod
    def from_dict(cls, d: dict | None) -> "ReconstructionOptions":
        d = _check_keys("reconstruction", d, cls)
        o = cls(**d)
        s = "reconstruction"
        _enum(s, "matcher", o.matcher, ("auto", "board", "exhaustive", "sequential"))
        _enum(s, "dense", o.dense, ("auto", "cpu", "cuda"))
        _enum(s, "camera_model", o.camera_model, ("SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV"))
        _number(s, "max_board_residual_mm", o.max_board_residual_mm, 0, exclusive=True)
        _number(s, "min_board_images", o.min_board_images, 3, integer=True)
        _number(s, "max_num_features", o.max_num_features, 256, integer=True)
        _number(s, "dense_max_image_size_px", o.dense_max_image_size_px, 256, integer=True)
        _number(s, "seed", o.seed, 0, integer=True)
        _number(s, "num_threads", o.num_threads, -1, integer=True)
        return o


@dataclass(frozen=True)
class CropPlane:
    """A cutting plane; it removes the half-space its normal points into."""

    name: str
    point_mm: tuple[float, float, float]
    normal: tuple[float, float, float]   # unit length after from_dict


@dataclass(frozen=True)
class CropOptions:
    """Config section ``crop``."""

    base_mm: float = 30.0
    planes: tuple[CropPlane, ...] = field(default_factory=tuple)

    @classmethod
    def from_dict(cls, d: dict | None) -> "CropOptions":
        d = _check_keys("crop", d, cls)
        base = _number("crop", "base_mm", d.get("base_mm", 30.0))
        raw = d.get("planes", []) or []
        if not isinstance(raw, (list, tuple)) or len(raw) > 3:
            raise InputError(f"crop.planes: {raw!r} is not accepted; expected a list of zero to three planes")
        planes = []
        for k, p in enumerate(raw):
            key = f"crop.planes[{k}]"
            if not isinstance(p, dict) or set(p) != {"name", "point_mm", "normal"}:
                raise InputError(f"{key}: {p!r} is not accepted; "
                                 "expected {name, point_mm: [x, y, z], normal: [x, y, z]}")
            vec = {}
            for name in ("point_mm", "normal"):
                v = np.asarray(p[name], dtype=object)
                if v.shape != (3,) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
                    raise InputError(f"{key}.{name}: {p[name]!r} is not accepted; expected three numbers")
                vec[name] = np.asarray(p[name], dtype=float)
            norm = float(np.linalg.norm(vec["normal"]))
            if not np.isfinite(norm) or norm < 1e-9:
                raise InputError(f"{key}.normal: {p['normal']!r} is not accepted; expected a non-zero vector")
            planes.append(CropPlane(str(p["name"]), tuple(vec["point_mm"].tolist()),
                                    tuple((vec["normal"] / norm).tolist())))
        return cls(base_mm=base, planes=tuple(planes))
