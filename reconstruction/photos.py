"""Photo intake: list, validate, orient, downscale and read the focal-length prior.

Phone photos carry their orientation in EXIF and come at 12-50 MP; SfM, board
detection and stereo all run on one set of *working images*: EXIF-rotated,
longest side at most ``max_image_size_px``, written as JPEG of quality 95 unless a
file needs no change (then it is copied byte for byte).  They are kept next to
the COLMAP model, whose cameras refer to them.  The focal prior is
read before any change and scaled with the image.
"""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.log import get_logger
from reconstruction import tolerances as tol

log = get_logger("reconstruction.photos")

_EXIF_IFD = 0x8769
_TAG_FOCAL_35MM = 41989      # FocalLengthIn35mmFilm
_TAG_ORIENTATION = 274
_SAFE_NAME = re.compile(r"^[A-Za-z0-9._-]+$")


@dataclass(frozen=True)
class WorkingImage:
    """One photo as used by the reconstruction.

    name: file name in the working image folder.  source: the original photo.
    width, height: pixels of the working image.  focal_px: focal-length prior in
    working-image pixels.  focal_source: "config", "exif" or "default".
    """

    name: str
    source: str
    width: int
    height: int
    focal_px: float
    focal_source: str


def list_photos(photos_dir: str | Path) -> list[Path]:
    """Sorted JPEG/PNG files of a folder; InputError when it is missing or holds none."""
    photos_dir = Path(photos_dir)
    if not photos_dir.is_dir():
        raise InputError(f"input.photos: {photos_dir}: folder not found; expected a folder of JPEG/PNG photos")
    files = sorted(p for p in photos_dir.iterdir() if p.is_file() and p.suffix.lower() in tol.PHOTO_SUFFIXES
                   and not p.name.startswith("."))
    if not files:
        raise InputError(f"input.photos: {photos_dir}: no photos found; expected {', '.join(tol.PHOTO_SUFFIXES)} files")
    return files


def _exif_focal_35mm(img) -> float | None:
    try:
        exif = img.getexif()
        value = exif.get_ifd(_EXIF_IFD).get(_TAG_FOCAL_35MM) or exif.get(_TAG_FOCAL_35MM)
        value = float(value) if value is not None else None
    except Exception:
        return None
    return value if value and np.isfinite(value) and value > 0 else None


def _working_names(photos: list[Path]) -> dict[Path, str]:
    """Stems for the working images: the photo's own stem when it is plain ASCII without spaces
    (COLMAP's pair lists split on spaces) and unique ignoring case, else an indexed, cleaned one."""
    stems = {}
    seen: set[str] = set()
    for k, p in enumerate(photos):
        stem = p.stem
        if not _SAFE_NAME.match(stem) or stem.lower() in seen:
            stem = f"{k:04d}_" + re.sub(r"[^A-Za-z0-9._-]", "_", stem)[:60]
        seen.add(stem.lower())
        stems[p] = stem
    return stems


def prepare_images(photos: list[Path], out_dir: Path, max_image_size_px: int,
                   focal_length_px: float | None = None) -> list[WorkingImage]:
    """Validate and convert photos into ``out_dir``; unreadable ones are skipped with a warning naming them.

    focal_length_px: prior in pixels of the photos as given (before downscaling), or None
    to read EXIF FocalLengthIn35mmFilm (f_px = f35 / 43.27 mm * image diagonal in px),
    falling back to DEFAULT_FOCAL_FACTOR * longest side.
    Raises InputError when fewer than MIN_PHOTOS usable photos remain.
    """
    from PIL import Image, ImageOps

    out_dir.mkdir(parents=True, exist_ok=True)
    images: list[WorkingImage] = []
    bad: list[str] = []
    names = _working_names(photos)
    for path in photos:
        try:
            with Image.open(path) as img:
                img.load()                                  # decodes fully: truncated files fail here
                f35 = _exif_focal_35mm(img)
                orientation = img.getexif().get(_TAG_ORIENTATION, 1)
                w0, h0 = img.size
                if w0 < 64 or h0 < 64:
                    raise ValueError(f"{w0}x{h0} px is too small")
                oriented = ImageOps.exif_transpose(img) if orientation not in (None, 1) else img
                ow, oh = oriented.size
                scale = min(1.0, max_image_size_px / max(ow, oh))
                w, h = (ow, oh) if scale == 1.0 else (int(round(ow * scale)), int(round(oh * scale)))
                unchanged = scale == 1.0 and oriented is img and img.mode == "RGB" and \
                    img.format in ("JPEG", "PNG")
                if unchanged:
                    name = names[path] + path.suffix.lower()
                    shutil.copyfile(path, out_dir / name)
                else:
                    name = names[path] + ".jpg"
                    if oriented.mode in ("I;16", "I;16B", "I;16L", "I"):   # 16-bit PNG: keep the top 8 bits
                        oriented = Image.fromarray((np.asarray(oriented, np.float64) / 256.0).clip(0, 255)
                                                   .astype(np.uint8))
                    rgb = oriented.convert("RGB")
                    if scale != 1.0:
                        rgb = rgb.resize((w, h), Image.Resampling.LANCZOS)
                    # JPEG at quality 95 without chroma subsampling: visually lossless for SIFT and
                    # stereo, and small enough to keep next to the COLMAP model
                    rgb.save(out_dir / name, format="JPEG", quality=95, subsampling=0)
        except Exception as exc:  # PIL raises OSError, SyntaxError, ValueError... for broken files
            bad.append(f"{path.name} ({str(exc).splitlines()[0][:60] if str(exc) else type(exc).__name__})")
            continue
        if focal_length_px is not None:
            # the prior refers to the photo as given; a 90° EXIF rotation keeps the focal length
            focal, source = focal_length_px * scale, "config"
        elif f35 is not None:
            focal, source = f35 / tol.FULL_FRAME_DIAGONAL_MM * float(np.hypot(w, h)), "exif"
        else:
            focal, source = tol.DEFAULT_FOCAL_FACTOR * max(w, h), "default"
        images.append(WorkingImage(name, str(path), w, h, float(focal), source))
    if bad:
        log.warning("skipped %d unreadable photo(s): %s", len(bad), "; ".join(bad))
    if len(images) < tol.MIN_PHOTOS:
        skipped = f" ({len(bad)} unreadable: {', '.join(b.split(' (')[0] for b in bad[:5])})" if bad else ""
        raise InputError(f"input.photos: {photos[0].parent}: only {len(images)} readable photo(s){skipped}; "
                         f"expected at least {tol.MIN_PHOTOS} JPEG/PNG photos")
    sources = sorted({im.focal_source for im in images})
    log.info("photos: %d usable of %d, working size up to %d px, focal prior from %s", len(images), len(photos),
             max(max(im.width, im.height) for im in images), "/".join(sources))
    return images
