"""Procedural textures for the synthetic renderer, baked once into arrays.

All textures are float32 RGB (or grey) in [0, 1], built from white noise filtered in
the Fourier domain (so they are seamless where the surface wraps around) plus drawn
dots, from a seeded ``numpy.random.Generator``: the same seed gives the same arrays.
Texel (i, j) (row, column) sits at texture coordinate (v, u) = (i, j);
:func:`bilinear` samples between texels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# --- sleeve (stockinette on the forearm), texture in (eccentric angle, z) -----------------
SLEEVE_TOP_MM = 200.0          # the sleeve covers the body up to here (wrist at ~205)
SLEEVE_HEM_MM = 5.0            # a ribbed hem band just below SLEEVE_TOP_MM
SLEEVE_Z0_MM = -5.0            # texture row 0
SLEEVE_DZ_MM = 0.2             # texture rows per mm: 1 / SLEEVE_DZ_MM
SLEEVE_U_TEXELS = 1536         # texels around (one full turn of eccentric angle)
SLEEVE_PERIMETER_MM = 210.0    # nominal perimeter used to make features roughly isotropic
SLEEVE_OCTAVES_MM = ((0.45, 0.55), (0.9, 0.9), (1.8, 1.0), (3.6, 0.8), (7.2, 0.5))  # (sigma mm, weight)
SLEEVE_CONTRAST = 1.8          # tanh gain on the normalised noise
SLEEVE_DOTS = 4000             # random dots drawn on top
SLEEVE_DOT_RADIUS_MM = (0.5, 2.2)
SLEEVE_DARK = (0.07, 0.09, 0.16)
SLEEVE_LIGHT = (0.86, 0.84, 0.76)

# --- skin (hand), triplanar lookup in a periodic square texture ---------------------------
SKIN_PERIOD_MM = 256.0
SKIN_TEXEL_MM = 0.25
SKIN_BASE = (0.80, 0.60, 0.50)
SKIN_VARIATION = ((1.0, 0.03), (4.0, 0.05), (16.0, 0.05))  # (sigma mm, relative amplitude): low contrast

# --- table (wood), texture over x, y ---------------------------------------------------
TABLE_HALF_MM = 700.0
TABLE_TEXEL_MM = 0.7
WOOD_LIGHT = (0.74, 0.55, 0.35)
WOOD_DARK = (0.42, 0.26, 0.14)
WOOD_GRAIN_PERIOD_MM = 9.0

# --- background environment (by ray direction) ---------------------------------------------
ENV_SIZE = (512, 1024)         # rows (elevation -90..90 deg), columns (azimuth)

BOARD_TEXTURE_PX_PER_MM = 6.0  # board print resolution (rounded to whole px per square)
BOARD_MARGIN_MM = 15.0         # white paper margin around the chessboard
PAPER_WHITE, INK_BLACK = 0.90, 0.06


def filtered_noise(shape: tuple[int, int], sigma_px: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """Periodic Gaussian-filtered white noise (rows, cols) float64, zero mean, unit std.

    sigma_px: (rows, cols) Gaussian sigma in texels.  Filtering is a product in the Fourier
    domain, so the result tiles seamlessly in both directions.
    """
    white = rng.standard_normal(shape)
    fy = np.fft.fftfreq(shape[0])[:, None]
    fx = np.fft.rfftfreq(shape[1])[None, :]
    transfer = np.exp(-2.0 * np.pi ** 2 * ((sigma_px[0] * fy) ** 2 + (sigma_px[1] * fx) ** 2))
    out = np.fft.irfft2(np.fft.rfft2(white) * transfer, s=shape)
    out -= out.mean()
    return out / max(out.std(), 1e-12)


def octave_noise(shape: tuple[int, int], octaves_px: list[tuple[float, float, float]],
                 rng: np.random.Generator) -> np.ndarray:
    """Sum of filtered_noise over octaves [(sigma_rows, sigma_cols, weight)], renormalised to unit std."""
    out = np.zeros(shape)
    for sy, sx, w in octaves_px:
        out += w * filtered_noise(shape, (sy, sx), rng)
    return out / max(out.std(), 1e-12)


def bilinear(tex: np.ndarray, v: np.ndarray, u: np.ndarray, wrap: tuple[bool, bool]) -> np.ndarray:
    """Sample tex (rows, cols[, C]) at texel coordinates v (N,), u (N,) -> (N[, C]) float32.

    wrap: (rows, cols) periodic or clamped.
    """
    rows, cols = tex.shape[:2]
    v = np.asarray(v, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    v0 = np.floor(v)
    u0 = np.floor(u)
    fv = (v - v0).astype(np.float32)
    fu = (u - u0).astype(np.float32)
    v0 = v0.astype(np.int64)
    u0 = u0.astype(np.int64)
    v1, u1 = v0 + 1, u0 + 1
    if wrap[0]:
        v0, v1 = v0 % rows, v1 % rows
    else:
        v0, v1 = np.clip(v0, 0, rows - 1), np.clip(v1, 0, rows - 1)
    if wrap[1]:
        u0, u1 = u0 % cols, u1 % cols
    else:
        u0, u1 = np.clip(u0, 0, cols - 1), np.clip(u1, 0, cols - 1)
    if tex.ndim == 3:
        fv, fu = fv[:, None], fu[:, None]
    top = tex[v0, u0] * (1 - fu) + tex[v0, u1] * fu
    bottom = tex[v1, u0] * (1 - fu) + tex[v1, u1] * fu
    return (top * (1 - fv) + bottom * fv).astype(np.float32)


def _mix(dark, light, w: np.ndarray) -> np.ndarray:
    dark, light = np.asarray(dark, np.float32), np.asarray(light, np.float32)
    return dark + (light - dark) * w[..., None].astype(np.float32)


def sleeve_texture(rng: np.random.Generator) -> np.ndarray:
    """(rows, SLEEVE_U_TEXELS, 3) float32: high-contrast multi-scale blotches and dots, wraps in u."""
    rows = int(round((SLEEVE_TOP_MM + 10.0 - SLEEVE_Z0_MM) / SLEEVE_DZ_MM))
    shape = (rows, SLEEVE_U_TEXELS)
    du = SLEEVE_PERIMETER_MM / SLEEVE_U_TEXELS
    octaves = [(s / SLEEVE_DZ_MM, s / du, w) for s, w in SLEEVE_OCTAVES_MM]
    lum = np.tanh(SLEEVE_CONTRAST * octave_noise(shape, octaves, rng)) * 0.5 + 0.5
    tex = _mix(SLEEVE_DARK, SLEEVE_LIGHT, lum)
    hue = [octave_noise(shape, [(s / SLEEVE_DZ_MM, s / du, 1.0) for s in (2.0, 8.0)], rng) for _ in range(2)]
    tint = np.stack([0.18 * hue[0], 0.10 * hue[1], -0.16 * hue[0]], axis=-1).astype(np.float32)
    tex = np.clip(tex + tint * (0.4 + lum[..., None]), 0.0, 1.0).astype(np.float32)
    # dots (ellipses in texel space: round on the surface), drawn also shifted by one period
    centers = rng.uniform([0.0, 0.0], [SLEEVE_U_TEXELS, rows], size=(SLEEVE_DOTS, 2))
    radii_mm = rng.uniform(*SLEEVE_DOT_RADIUS_MM, size=SLEEVE_DOTS)
    bright = rng.random(SLEEVE_DOTS) < 0.5
    colors = np.where(bright[:, None], rng.uniform(0.75, 1.0, (SLEEVE_DOTS, 3)), rng.uniform(0.0, 0.25, (SLEEVE_DOTS, 3)))
    for (cu, cv), r, col in zip(centers, radii_mm, colors):
        axes = (max(1, int(round(r / du))), max(1, int(round(r / SLEEVE_DZ_MM))))
        for shift in (-SLEEVE_U_TEXELS, 0, SLEEVE_U_TEXELS):
            cv2.ellipse(tex, (int(round(cu + shift)), int(round(cv))), axes, 0.0, 0.0, 360.0,
                        tuple(float(c) for c in col), thickness=-1, lineType=cv2.LINE_8)
    # ribbed hem: darker band with vertical ribs
    z = SLEEVE_Z0_MM + SLEEVE_DZ_MM * np.arange(rows)
    hem = (z > SLEEVE_TOP_MM - SLEEVE_HEM_MM)[:, None]
    ribs = 0.5 + 0.5 * np.cos(2.0 * np.pi * np.arange(SLEEVE_U_TEXELS) / 12.0)[None, :]
    hem_color = _mix((0.10, 0.12, 0.20), (0.30, 0.34, 0.45), np.broadcast_to(ribs, shape))
    tex = np.where(hem[..., None], hem_color, tex).astype(np.float32)
    return np.ascontiguousarray(tex)


def skin_texture(rng: np.random.Generator) -> np.ndarray:
    """(n, n, 3) float32 periodic skin with low-contrast mottling (period SKIN_PERIOD_MM)."""
    n = int(round(SKIN_PERIOD_MM / SKIN_TEXEL_MM))
    mod = np.zeros((n, n))
    for sigma_mm, amp in SKIN_VARIATION:
        s = sigma_mm / SKIN_TEXEL_MM
        mod += amp * filtered_noise((n, n), (s, s), rng)
    redness = 0.03 * filtered_noise((n, n), (24.0 / SKIN_TEXEL_MM,) * 2, rng)
    base = np.asarray(SKIN_BASE, np.float32)
    tex = base * (1.0 + mod[..., None]).astype(np.float32)
    tex[..., 0] += redness.astype(np.float32)
    return np.ascontiguousarray(np.clip(tex, 0.0, 1.0).astype(np.float32))


def wood_texture(rng: np.random.Generator) -> np.ndarray:
    """(n, n, 3) float32 wood grain over the table, x along columns, y along rows."""
    n = int(round(2 * TABLE_HALF_MM / TABLE_TEXEL_MM))
    t = TABLE_TEXEL_MM
    warp = filtered_noise((n, n), (60.0 / t, 200.0 / t), rng)
    fine = filtered_noise((n, n), (0.4 / t, 12.0 / t), rng)
    pores = filtered_noise((n, n), (0.6 / t, 0.6 / t), rng)
    y = (np.arange(n) * t)[:, None]
    phase = y / WOOD_GRAIN_PERIOD_MM + 1.6 * warp + 0.25 * fine
    grain = (0.5 + 0.5 * np.cos(2.0 * np.pi * phase)) ** 3
    w = np.clip(0.75 - 0.55 * grain + 0.08 * fine + 0.05 * pores, 0.0, 1.0)
    return np.ascontiguousarray(_mix(WOOD_DARK, WOOD_LIGHT, w))


def environment_texture(rng: np.random.Generator) -> np.ndarray:
    """(rows, cols, 3) float32 room-like background by direction (elevation rows, azimuth columns)."""
    rows, cols = ENV_SIZE
    blobs = filtered_noise((rows, cols), (12.0, 24.0), rng)
    detail = filtered_noise((rows, cols), (1.5, 3.0), rng)
    el = np.linspace(-0.5 * np.pi, 0.5 * np.pi, rows)[:, None]
    base = 0.55 + 0.15 * np.sin(el)
    lum = np.clip(base + 0.12 * blobs + 0.05 * detail, 0.0, 1.0)
    tex = _mix((0.30, 0.32, 0.36), (0.92, 0.90, 0.86), lum)
    return np.ascontiguousarray(tex)


@dataclass(frozen=True)
class Textures:
    """The baked textures of one scene (see the module constants for their coordinates)."""

    sleeve: np.ndarray
    skin: np.ndarray
    wood: np.ndarray
    environment: np.ndarray
    board: np.ndarray            # (rows, cols) float32 grey in [0, 1], from board.board_image
    board_px_per_mm: float
    board_margin_mm: float


def bake_textures(rng: np.random.Generator, board_grey_u8: np.ndarray, board_px_per_mm: float,
                  board_margin_mm: float) -> Textures:
    """All textures, in a fixed order of draws from ``rng``."""
    board = PAPER_WHITE * (board_grey_u8.astype(np.float32) / 255.0) + INK_BLACK * (1.0 - board_grey_u8 / 255.0)
    return Textures(sleeve=sleeve_texture(rng), skin=skin_texture(rng), wood=wood_texture(rng),
                    environment=environment_texture(rng), board=board.astype(np.float32),
                    board_px_per_mm=board_px_per_mm, board_margin_mm=board_margin_mm)
