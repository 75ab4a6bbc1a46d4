"""Scene nodes that are updated in place, not made again, when the studio redraws.

Re-adding a viser node under the same name replaces it: the browser unmounts the old object
and builds a new one with a new material, whose shader it compiles again.  In a software
renderer (chromium's SwiftShader, on machines without a GPU) that costs a few hundred
milliseconds per edit, most of the studio's latency.  Setting a live node's properties instead
(``handle.vertices = ...``) sends only the new arrays, and the browser keeps the material.
:class:`SceneNodes` does that for the node kinds the studio redraws; a node's style (colour,
opacity, size) is fixed when it is first made.  All positions in viser's scene units (m).
"""

from __future__ import annotations

import numpy as np


class SceneNodes:
    """Named scene nodes of one viser server, made on first use and updated in place after."""

    def __init__(self, scene):
        self.scene = scene
        self._nodes: dict[str, object] = {}

    def _update(self, name: str, **props) -> bool:
        h = self._nodes.get(name)
        if h is None:
            return False
        for key, value in props.items():
            setattr(h, key, value)
        if not h.visible:
            h.visible = True
        return True

    def mesh(self, name: str, vertices: np.ndarray, faces: np.ndarray, **style) -> None:
        """A triangle mesh: vertices (V, 3) float, faces (F, 3) int; style: add_mesh_simple's keywords."""
        v, f = np.asarray(vertices, dtype=np.float32), np.asarray(faces, dtype=np.uint32)
        if not self._update(name, vertices=v, faces=f):
            self._nodes[name] = self.scene.add_mesh_simple(name, v, f, **style)

    def segments(self, name: str, points: np.ndarray, colors, **style) -> None:
        """Line segments: points (S, 2, 3) float; colors (S, 2, 3) uint8 or one RGB triple."""
        p = np.asarray(points, dtype=np.float32)
        c = np.asarray(colors, dtype=np.uint8)
        if c.ndim == 1:
            c = np.broadcast_to(c, p.shape).copy()
        if not self._update(name, points=p, colors=c):
            self._nodes[name] = self.scene.add_line_segments(name, p, colors=c, **style)

    def points(self, name: str, points: np.ndarray, colors: np.ndarray, **style) -> None:
        """A point cloud: points (N, 3) float, colors (N, 3) uint8."""
        p, c = np.asarray(points, dtype=np.float32), np.asarray(colors, dtype=np.uint8)
        if not self._update(name, points=p, colors=c):
            self._nodes[name] = self.scene.add_point_cloud(name, points=p, colors=c, **style)

    def label(self, name: str, text: str, position) -> None:
        pos = np.asarray(position, dtype=np.float64)
        if not self._update(name, text=text, position=pos):
            self._nodes[name] = self.scene.add_label(name, text, position=pos)

    def sphere(self, name: str, position, **style) -> None:
        pos = np.asarray(position, dtype=np.float64)
        if not self._update(name, position=pos):
            self._nodes[name] = self.scene.add_icosphere(name, position=pos, **style)

    def hide(self, name: str) -> None:
        """Hide a node (shown again by the next update of it)."""
        h = self._nodes.get(name)
        if h is not None and h.visible:
            h.visible = False
