"""The reduced stiffness model (mechanics/rbsm.py) against closed form, and its invariances."""

from __future__ import annotations

import numpy as np
import pytest

from mechanics.rbsm import wrist_compliance

Z = np.array([[0.0, 0.0, 1.0]])


def ring_tube(sides: int = 16, radius: float = 40.0, rings=(0.0, 30.0, 60.0)):
    """A prism of ``sides`` faces round, ``len(rings)`` rings (z mm): vertices (1, V, 3), faces,
    edges, edge_faces (shared edges are creases) and, per edge, its ring (z of both ends) or -1."""
    t = 2 * np.pi * np.arange(sides) / sides
    v = np.concatenate([np.stack([radius * np.cos(t), radius * np.sin(t), np.full(sides, z)], 1) for z in rings])
    faces = []
    for r in range(len(rings) - 1):
        for j in range(sides):
            a, b = r * sides + j, r * sides + (j + 1) % sides
            faces += [(a, b, b + sides), (a, b + sides, a + sides)]
    faces = np.array(faces)
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    f_of = np.tile(np.arange(len(faces)), 3)
    edges, inv = np.unique(e, axis=0, return_inverse=True)
    edge_faces = np.full((len(edges), 2), -1)
    for k, f in zip(inv.ravel(), f_of):
        edge_faces[k, 0 if edge_faces[k, 0] < 0 else 1] = f
    z = v[edges, 2]
    ring = np.where(np.isclose(z[:, 0], z[:, 1]), z[:, 0], -1.0)
    return v[None], faces, edges, edge_faces, ring


def test_a_ring_crease_bends_as_its_strips_stretch():
    """Two rigid rings joined by one ring of crease strips (all other creases nearly rigid): the
    bending stiffness is k_n ∮ y² ds + k_rot ∮ (x·s)² ds with k_n = E' H / w, k_rot = E' H³ / (12 w);
    the polygon's edges are straight, so two-point Gauss is exact."""
    v, faces, edges, edge_faces, ring = ring_tube()
    w = np.where(ring == 30.0, 3.0, 0.03)[None]
    E, nu, H = 1.2, 0.45, 1.0
    c = wrist_compliance(v, faces, edges, edge_faces, w, E, nu, H, np.zeros((0, 2), int), held_mm=20.0, long_axis=Z)
    ep = E / (1 - nu ** 2)
    p = v[0, :16]
    q = np.roll(p, -1, axis=0)
    L = np.linalg.norm(q - p, axis=1)
    s = (q - p) / L[:, None]
    y2 = (p[:, 1] ** 2 + p[:, 1] * q[:, 1] + q[:, 1] ** 2) / 3.0          # mean of y² along each edge
    K = ep * H / 3.0 * np.sum(L * y2) + ep * H ** 3 / (12 * 3.0) * np.sum(L * s[:, 0] ** 2)
    # the x and y axes are equivalent on a regular 16-gon: both eigenvalues are 1 / K
    assert c["bending_max"][0] == pytest.approx(1.0 / K, rel=0.03)
    assert c["bending_min"][0] == pytest.approx(1.0 / K, rel=0.03)
    assert c["held_faces"][0] == 32 and c["hand_faces"][0] == 32


def test_compliance_scales_with_one_over_the_modulus_and_grows_with_the_width():
    v, faces, edges, edge_faces, ring = ring_tube()
    w = np.where(ring == 30.0, 3.0, 0.03)[None]
    ties = np.zeros((0, 2), int)
    a = wrist_compliance(v, faces, edges, edge_faces, w, 1.2, 0.45, 1.0, ties, held_mm=20.0, long_axis=Z)
    b = wrist_compliance(v, faces, edges, edge_faces, w, 2.4, 0.45, 1.0, ties, held_mm=20.0, long_axis=Z)
    wide = wrist_compliance(v, faces, edges, edge_faces, np.where(ring == 30.0, 6.0, 0.03)[None], 1.2, 0.45, 1.0,
                            ties, held_mm=20.0, long_axis=Z)
    for k in ("bending_max", "torsion"):
        assert b[k][0] == pytest.approx(0.5 * a[k][0], rel=1e-6)
        assert wide[k][0] > 1.8 * a[k][0]


def test_the_designs_of_a_batch_do_not_depend_on_each_other():
    v, faces, edges, edge_faces, ring = ring_tube()
    w = np.where(ring == 30.0, 3.0, 0.03)
    v2 = np.concatenate([v, v * [1.2, 1.0, 1.0]])
    both = wrist_compliance(v2, faces, edges, edge_faces, np.stack([w, w]), 1.2, 0.45, 1.0, np.zeros((0, 2), int),
                            held_mm=20.0, long_axis=np.tile(Z, (2, 1)))
    one = wrist_compliance(v2[1:], faces, edges, edge_faces, w[None], 1.2, 0.45, 1.0, np.zeros((0, 2), int),
                           held_mm=20.0, long_axis=Z)
    assert both["bending_max"][1] == pytest.approx(one["bending_max"][0], rel=1e-9)
    assert both["bending_max"][0] > both["bending_max"][1]        # the wider ellipse is stiffer about one axis
