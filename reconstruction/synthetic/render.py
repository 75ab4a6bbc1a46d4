"""CPU ray-cast renderer of the arm on the board (open3d RaycastingScene, no OpenGL).

Scene (world frame, mm): the arm mesh (body, thumb, fingers), the printed board (paper
quad at z = 0 with the ChArUco texture and a white margin, 3 mm thick), a wooden table
top at z = -3 and a room-like environment for rays that hit nothing.  Shading is
Lambert with two fixed directional lights plus ambient (view-independent, no shadows).
Each pixel is the mean of supersample x supersample rays (box anti-aliasing).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from reconstruction.board import BoardSpec
from reconstruction.synthetic import arm_model as am
from reconstruction.synthetic import textures as tx
from reconstruction.synthetic.cameras import PinholeCamera

BOARD_THICKNESS_MM = 3.0
BOARD_EDGE_GREY = 0.75
LIGHTS = (((0.30, -0.50, 0.80), 0.62), ((-0.70, 0.40, 0.35), 0.24))  # (direction towards the light, intensity)
AMBIENT = 0.30
OCCLUSION_TOLERANCE_MM = 0.5   # a point is visible when the first hit is at most this much before it

# geometry kinds (indices into Scene.kinds)
BODY, HAND, PAPER, BOARD_EDGE, TABLE = range(5)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _box_sides(x0, x1, y0, y1, z0, z1) -> tuple[np.ndarray, np.ndarray]:
    """Four vertical side quads of an axis-aligned box (vertices (16, 3), faces (8, 3))."""
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    v, f = [], []
    for k in range(4):
        (ax, ay), (bx, by) = corners[k], corners[(k + 1) % 4]
        base = len(v)
        v += [(ax, ay, z0), (bx, by, z0), (bx, by, z1), (ax, ay, z1)]
        f += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.asarray(v, float), np.asarray(f, np.int64)


def _quad(x0, x1, y0, y1, z) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)], float)
    return v, np.array([(0, 1, 2), (0, 2, 3)], np.int64)


@dataclass
class Hits:
    """First hits of N rays: kind (N,) int (-1 = nothing), points (N, 3) mm, unit normals (N, 3), t (N,)."""

    kind: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    t: np.ndarray


class Scene:
    """The ray-casting scene and its textures."""

    def __init__(self, arm: am.ArmMesh, board: BoardSpec, textures: tx.Textures):
        self.board = board
        self.textures = textures
        self.paper_half_mm = (board.width_mm / 2 + textures.board_margin_mm,
                              board.height_mm / 2 + textures.board_margin_mm)
        hx, hy = self.paper_half_mm
        body_v, body_f = arm.part("body")
        fs = arm.parts["thumb"]["faces"][0]
        vs = arm.parts["thumb"]["vertices"][0]
        hand_v, hand_f = arm.vertices[vs:], arm.faces[fs:] - vs
        meshes = {
            BODY: (body_v, body_f),
            HAND: (hand_v, hand_f),
            PAPER: _quad(-hx, hx, -hy, hy, 0.0),
            BOARD_EDGE: _box_sides(-hx, hx, -hy, hy, -BOARD_THICKNESS_MM, 0.0),
            TABLE: _quad(-tx.TABLE_HALF_MM, tx.TABLE_HALF_MM, -tx.TABLE_HALF_MM, tx.TABLE_HALF_MM,
                         -BOARD_THICKNESS_MM),
        }
        self._scene = o3d.t.geometry.RaycastingScene()
        self._kind_of_geometry = {}
        for kind, (v, f) in meshes.items():
            gid = self._scene.add_triangles(o3d.core.Tensor(np.asarray(v, np.float32)),
                                            o3d.core.Tensor(np.asarray(f, np.uint32)))
            self._kind_of_geometry[gid] = kind
        self._lut = np.full(max(self._kind_of_geometry) + 1, -1, np.int64)
        for gid, kind in self._kind_of_geometry.items():
            self._lut[gid] = kind

    # --- rays ---------------------------------------------------------------------------
    def cast(self, origins_mm: np.ndarray, directions: np.ndarray) -> Hits:
        """First hits of rays (N, 3) origins and (N, 3) unit directions (world, mm).

        Hit points are float64 (origin + t * direction); normals are the (unit) face normals,
        turned towards the ray's origin.
        """
        rays = np.empty((len(directions), 6), np.float32)
        rays[:, :3] = origins_mm
        rays[:, 3:] = directions
        ans = self._scene.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy()
        hit = np.isfinite(t)
        kind = np.full(len(t), -1, np.int64)
        kind[hit] = self._lut[ans["geometry_ids"].numpy()[hit].astype(np.int64)]
        t = t.astype(np.float64)
        points = np.asarray(origins_mm, np.float64) + np.where(hit, t, 0.0)[:, None] * directions
        normals = ans["primitive_normals"].numpy()
        flip = np.einsum("ij,ij->i", normals, rays[:, 3:]) > 0.0
        normals[flip] *= -1.0
        return Hits(kind=kind, points=points, normals=normals, t=t)

    def visible(self, center_mm: np.ndarray, points_mm: np.ndarray) -> np.ndarray:
        """(N,) bool: world points not occluded from the camera centre (3,)."""
        d = np.asarray(points_mm, np.float64) - center_mm
        dist = np.linalg.norm(d, axis=1)
        hits = self.cast(np.broadcast_to(center_mm, d.shape).astype(np.float64), d / dist[:, None])
        return hits.t >= dist - OCCLUSION_TOLERANCE_MM

    # --- shading --------------------------------------------------------------------------
    def albedo(self, hits: Hits, directions: np.ndarray) -> np.ndarray:
        """(N, 3) float32 surface colour at the hits (environment colour where nothing was hit)."""
        T = self.textures
        out = np.zeros((len(hits.kind), 3), np.float32)
        p, n, kind = hits.points, hits.normals, hits.kind
        # body: sleeve below SLEEVE_TOP_MM (texture in eccentric angle, z), skin above
        body = kind == BODY
        sleeve = body & (p[:, 2] <= tx.SLEEVE_TOP_MM)
        if np.any(sleeve):
            _, t, _ = am.to_section_coords(p[sleeve])
            u = np.mod(t, 2.0 * np.pi) / (2.0 * np.pi) * T.sleeve.shape[1]
            v = (p[sleeve, 2] - tx.SLEEVE_Z0_MM) / tx.SLEEVE_DZ_MM
            out[sleeve] = tx.bilinear(T.sleeve, v, u, wrap=(False, True))
        skin = (body & ~sleeve) | (kind == HAND)
        if np.any(skin):
            out[skin] = self._skin(p[skin], n[skin])
        paper = kind == PAPER
        if np.any(paper):
            ppm, m = T.board_px_per_mm, T.board_margin_mm
            col = (p[paper, 0] + self.board.width_mm / 2 + m) * ppm - 0.5
            row = (self.board.height_mm / 2 - p[paper, 1] + m) * ppm - 0.5
            out[paper] = tx.bilinear(T.board, row, col, wrap=(False, False))[:, None]
        out[kind == BOARD_EDGE] = BOARD_EDGE_GREY
        table = kind == TABLE
        if np.any(table):
            col = (p[table, 0] + tx.TABLE_HALF_MM) / tx.TABLE_TEXEL_MM
            row = (p[table, 1] + tx.TABLE_HALF_MM) / tx.TABLE_TEXEL_MM
            out[table] = tx.bilinear(T.wood, row, col, wrap=(False, False))
        miss = kind < 0
        if np.any(miss):
            d = directions[miss]
            rows, cols = T.environment.shape[:2]
            col = (np.arctan2(d[:, 1], d[:, 0]) + np.pi) / (2.0 * np.pi) * cols
            row = (np.arcsin(np.clip(d[:, 2], -1.0, 1.0)) + 0.5 * np.pi) / np.pi * (rows - 1)
            out[miss] = tx.bilinear(T.environment, row, col, wrap=(False, True))
        return out

    def _skin(self, p: np.ndarray, n: np.ndarray) -> np.ndarray:
        """Triplanar lookup of the periodic skin texture: (N, 3) float32."""
        w = n ** 4
        w /= w.sum(axis=1, keepdims=True)
        s = 1.0 / tx.SKIN_TEXEL_MM
        tex = self.textures.skin
        out = (tx.bilinear(tex, p[:, 2] * s, p[:, 1] * s, (True, True)) * w[:, 0:1].astype(np.float32)
               + tx.bilinear(tex, p[:, 2] * s, p[:, 0] * s, (True, True)) * w[:, 1:2].astype(np.float32)
               + tx.bilinear(tex, p[:, 1] * s, p[:, 0] * s, (True, True)) * w[:, 2:3].astype(np.float32))
        return out

    def shade(self, hits: Hits, directions: np.ndarray) -> np.ndarray:
        """(N, 3) float32 radiance in [0, 1]: albedo x (ambient + sum of Lambert terms)."""
        color = self.albedo(hits, directions)
        lit = hits.kind >= 0
        light = np.full(len(color), AMBIENT, np.float64)
        for direction, intensity in LIGHTS:
            light += intensity * np.maximum(hits.normals @ _unit(direction).astype(np.float32), 0.0)
        color[lit] *= light[lit, None].astype(np.float32)
        return np.clip(color, 0.0, 1.0)

    def render(self, camera: PinholeCamera, world_from_cam: np.ndarray, supersample: int = 2) -> np.ndarray:
        """(height, width, 3) float32 image in [0, 1] seen by ``camera`` at pose world_from_cam (4, 4)."""
        s = int(supersample)
        d = _camera_rays(camera, s) @ world_from_cam[:3, :3].T.astype(np.float32)
        origin = np.broadcast_to(world_from_cam[:3, 3], d.shape)
        rgb = self.shade(self.cast(origin, d), d)
        img = rgb.reshape(camera.height, s, camera.width, s, 3).mean(axis=(1, 3))
        return img.astype(np.float32)


@functools.lru_cache(maxsize=4)
def _camera_rays(camera: PinholeCamera, supersample: int) -> np.ndarray:
    """(height*s * width*s, 3) float32 unit ray directions in the camera frame, row-major over
    the supersampled grid; sample (i, j) of pixel (col, row) sits at COLMAP pixel coordinates
    (col + (j + 0.5)/s, row + (i + 0.5)/s)."""
    s = supersample
    offsets = (np.arange(s) + 0.5) / s
    u = (np.arange(camera.width)[:, None] + offsets[None, :]).reshape(-1)
    v = (np.arange(camera.height)[:, None] + offsets[None, :]).reshape(-1)
    uu, vv = np.meshgrid(u, v)
    d = np.stack([(uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy, np.ones_like(uu)], -1).reshape(-1, 3)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d.astype(np.float32)
    d.setflags(write=False)
    return d
