"""Fit of the orthosis to the arm (design.fit): the clearance, and no pressure points anywhere along it.

Ground truth: the analytic arm of reconstruction.synthetic (arm_model) at three proportions
(reconstruction.synthetic.arm_variants: the bundled arm and two others), its exact sections as
the ellipse stack and points sampled from its exact mesh as the cloud.  The realised folded form
(the FOLD file's and the 3MF's) is measured with an independent reader: open3d's ray casting
(distance to its triangles, inside/outside the capped shell), not design.fit's own geometry.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from design.ellipse_set import EllipseSet
from design.fit import (Arm, FitOptions, body_points, fit_design, gap_map, inside_by_ray, nearest_on_mesh,
                        offset_stack, signed_gap, tube_triangles)
from design.optimize import DesignOptions
from design.stage import spread_heights
from design.tolerances import FLAT_STRAIN_BUDGET
from design.yoshimura import flat_topology
from pipeline.errors import InputError
from reconstruction.synthetic import arm_model as am
from reconstruction.synthetic.arm_variants import BODY, ArmVariant, sample_arm

ARMS = {"bundled": (1.0, 1.0), "slim_short": (0.85, 0.9), "broad_long": (1.15, 1.1)}


def exact_stack(scale_xy: float, scale_z: float) -> EllipseSet:
    """The exact ellipse stack of a scaled arm every 5 mm from 30 mm to the wrist's 250 mm (scaled)."""
    h = np.arange(30.0, 5.0 * np.floor(250.0 * scale_z / 5.0) + 1e-9, 5.0)
    prof = am.body_profile(h / scale_z)
    return EllipseSet(h, np.column_stack([scale_xy * prof["center_mm"], h]), np.mod(prof["theta_rad"], np.pi),
                      scale_xy * prof["a_mm"], scale_xy * prof["b_mm"], source="exact")


def open3d_signed_gap(points: np.ndarray, tube: np.ndarray) -> np.ndarray:
    """Signed gap of points (N, 3) to the tube (ζ, n, 3) by open3d: distance to its triangles,
    negative outside the shell closed by fans on its end rings."""
    import open3d as o3d

    from design.yoshimura import folded_mesh

    V, F = folded_mesh(tube)
    zeta, n = tube.shape[:2]
    q = o3d.core.Tensor(points.astype(np.float32))
    scene = o3d.t.geometry.RaycastingScene(nthreads=1)
    scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
    dist = scene.compute_distance(q, nthreads=1).numpy().astype(np.float64)
    i = np.arange(n)
    caps = np.vstack([np.stack([np.full(n, zeta * n), (i + 1) % n, i], 1),
                      np.stack([np.full(n, zeta * n + 1), (zeta - 1) * n + i, (zeta - 1) * n + (i + 1) % n], 1)])
    shell = o3d.t.geometry.RaycastingScene(nthreads=1)
    shell.add_triangles(o3d.core.Tensor(np.vstack([V, tube[0].mean(0), tube[-1].mean(0)]).astype(np.float32)),
                        o3d.core.Tensor(np.vstack([F, caps]).astype(np.uint32)))
    inside = shell.compute_occupancy(q, nthreads=1, nsamples=3).numpy() > 0.5
    return np.where(inside, dist, -dist)


# -- geometry -------------------------------------------------------------------------------------
def staggered_prism(radius_mm: float, n: int, heights_mm) -> np.ndarray:
    """Regular n-gons (vertex radius radius_mm) at the heights, each turned half a step: a Yoshimura tube."""
    h = np.asarray(heights_mm, dtype=np.float64)
    ang = 2 * np.pi * (np.arange(n)[None, :] + 0.5 * np.arange(len(h))[:, None]) / n
    return np.stack([radius_mm * np.cos(ang), radius_mm * np.sin(ang), np.broadcast_to(h[:, None], ang.shape)], -1)


def test_signed_gap_agrees_with_open3d_and_with_the_prism_by_hand():
    tube = staggered_prism(40.0, 6, [0.0, 30.0, 60.0, 90.0])
    rng = np.random.default_rng(3)
    z = rng.uniform(-5, 95, 4000)
    z[:200] = 30.0                                   # exactly at a ring: rays along its edges
    r = rng.uniform(20.0, 45.0, len(z))
    t = rng.uniform(0, 2 * np.pi, len(z))
    pts = np.column_stack([r * np.cos(t), r * np.sin(t), z])
    gap, idx, _ = signed_gap(pts, tube)
    assert np.array_equal(idx, np.flatnonzero((z >= 0) & (z <= 90)))      # the tube's range only
    np.testing.assert_allclose(gap, open3d_signed_gap(pts[idx], tube), atol=2e-3)
    # beyond the vertex radius every point is outside; within the inradius of every section, inside
    assert np.all(gap[r[idx] > 40.0] < 0) and np.all(gap[r[idx] < 40.0 * np.cos(np.pi / 6) ** 2] > 0)


def test_nearest_on_mesh_matches_every_pair():
    tri = tube_triangles(staggered_prism(30.0, 5, [0.0, 40.0, 70.0]))
    pts = np.random.default_rng(1).uniform(-40, 70, (500, 3))
    d, f, foot = nearest_on_mesh(pts, tri)
    from design._mesh_reference import _closest_on_triangles

    P, T = np.repeat(pts, len(tri), 0), np.tile(tri, (len(pts), 1, 1))
    every = np.linalg.norm(P - _closest_on_triangles(P, T[:, 0], T[:, 1], T[:, 2]), axis=1).reshape(len(pts), -1)
    np.testing.assert_allclose(d, every.min(axis=1), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts - foot, axis=1), d, atol=1e-12)
    assert np.all(inside_by_ray(np.array([[0.0, 0.0, 35.0]]), tri)) and not inside_by_ray(np.array([[50.0, 0, 35]]), tri)


def test_compiled_mesh_queries_match_the_numpy_reference():
    """design._mesh_kernel against design._mesh_reference on tilted, uneven tubes: the same nearest
    distance (1e-12 mm), face and foot, and the same ray crossings for every point."""
    from design._mesh_reference import _closest_on_triangles, crossings_numpy, nearest_on_mesh_numpy
    from design.fit import _crossings

    rng = np.random.default_rng(7)
    for n, heights in ((5, [0.0, 40.0, 70.0]), (7, [0.0, 25.0, 60.0, 95.0, 120.0])):
        V = staggered_prism(30.0, n, heights) + rng.normal(0.0, 2.0, (len(heights), n, 3))
        tri = tube_triangles(V)
        pts = rng.uniform([-45, -45, -10], [45, 45, heights[-1] + 10], (3000, 3))
        d, f, foot = nearest_on_mesh(pts, tri)
        d_ref, f_ref, foot_ref = nearest_on_mesh_numpy(pts, tri)
        np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-12)
        # the face may differ only at a tie (a foot on an edge or corner two faces share): then it is
        # as near, and the foot the same point
        t = tri[f]
        on_face = np.linalg.norm(pts - _closest_on_triangles(pts, t[:, 0], t[:, 1], t[:, 2]), axis=1)
        np.testing.assert_allclose(on_face, d_ref, rtol=0, atol=1e-12)
        assert np.mean(f == f_ref) > 0.9
        np.testing.assert_allclose(foot, foot_ref, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(_crossings(pts, tri), crossings_numpy(pts, tri))
    empty = nearest_on_mesh(np.zeros((0, 3)), tri)
    assert [a.shape for a in empty] == [(0,), (0,), (0, 3)]


def test_offset_stack_and_the_body_band():
    E = exact_stack(1.0, 1.0)
    grown = offset_stack(E, 2.0)
    np.testing.assert_allclose(grown.a_mm - E.a_mm, 2.0)
    np.testing.assert_allclose(grown.b_mm - E.b_mm, 2.0)
    assert np.array_equal(grown.center_mm, E.center_mm)
    # points on the stack are body; 3 mm beyond it (a thumb root, a stray point) are not
    arm = Arm.from_stack(E)
    c = E.center_mm[10]
    p = arm.points[np.abs(arm.points[:, 2] - E.heights_mm[10]) < 1e-9]
    out = c + (p - c) * 1.2
    assert body_points(p, E).all() and not body_points(out, E).any()


def test_fit_options_refuse_negative_values():
    with pytest.raises(InputError, match=r"^design\.clearance_mm: -1 is not accepted; expected a value from 0 to 20$"):
        FitOptions(clearance_mm=-1)
    with pytest.raises(InputError, match=r"^design\.max_protrusion_mm: 'x' has the wrong type"):
        FitOptions(max_protrusion_mm="x")


# -- acceptance: three arms, exact geometry -----------------------------------------------------------
@pytest.fixture(scope="module", params=sorted(ARMS))
def fitted(request):
    sx, sz = ARMS[request.param]
    E = exact_stack(sx, sz)
    sample = sample_arm(ArmVariant(request.param, scale_xy=sx, scale_z=sz), density_per_mm2=1.0, seed=2)
    cloud = sample["points"][sample["label"] == BODY]           # the thumb passes through the thumb hole
    S = E.subset(spread_heights(E, 7))
    dopts = DesignOptions(polygon_degree=7, weights=(10.0, 1.0))
    fopts = FitOptions()
    fd = fit_design(S, dopts, Arm.from_cloud(cloud, E), fopts)
    return request.param, E, S, cloud, fd, fopts


def test_printed_form_keeps_the_arm_inside_and_the_clearance(fitted):
    """Every exact-mesh point within the orthosis lies at most max_protrusion_mm outside the inner face
    of the realised folded form, measured independently; the mean gap is within 1 mm of the clearance."""
    name, E, S, cloud, fd, fopts = fitted
    p = fd.pattern
    topo = p.topology
    tube = np.empty((topo.zeta * topo.n, 3))
    tube[topo.vertex_folded] = p.folded_mm                     # the FOLD file's folded form
    tube = tube.reshape(topo.zeta, topo.n, 3)
    lo, hi = tube[0, :, 2].max(), tube[-1, :, 2].min()
    within = cloud[(cloud[:, 2] >= lo) & (cloud[:, 2] <= hi)]
    assert len(within) > 30000
    # beyond the closed sections, up to the end rings' extreme corners, the rim: points whose foot on
    # the tube lies inside a face, signed by that face's plane (open3d, independently of design.fit)
    import open3d as o3d

    from design.yoshimura import folded_mesh

    z = cloud[:, 2]
    rim = cloud[((z >= tube[0, :, 2].min()) & (z < lo)) | ((z > hi) & (z <= tube[-1, :, 2].max()))]
    V, F = folded_mesh(tube)
    scene = o3d.t.geometry.RaycastingScene(nthreads=1)
    scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
    near = scene.compute_closest_points(o3d.core.Tensor(rim.astype(np.float32)), nthreads=1)
    foot, tri_id = near["points"].numpy().astype(np.float64), near["primitive_ids"].numpy().astype(np.int64)
    uv = near["primitive_uvs"].numpy().astype(np.float64)          # barycentric (u, v) of the foot
    t = V[F[tri_id]]
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])         # outward: faces CCW seen from outside
    # distance of the foot from each edge: barycentric weight times the height over that edge
    bary = np.column_stack([1.0 - uv.sum(axis=1), uv])
    edge = np.linalg.norm(t[:, [2, 0, 1]] - t[:, [1, 2, 0]], axis=2)   # the edge opposite each corner
    covered = np.all(bary * np.linalg.norm(normal, axis=1)[:, None] / edge >= 0.5, axis=1)
    dist = np.linalg.norm(rim - foot, axis=1)
    rim_gap = np.where(np.einsum("ij,ij->i", rim - foot, normal) > 0, -dist, dist)[covered]
    gap = np.concatenate([open3d_signed_gap(within, tube), rim_gap])
    assert -gap.min() <= fopts.max_protrusion_mm, f"{name}: arm {-gap.min():.3f} mm outside the inner face"
    assert abs(gap.mean() - fopts.clearance_mm) <= 1.0, f"{name}: mean gap {gap.mean():.2f} mm"
    assert fd.report.protrusion_max_mm == pytest.approx(max(0.0, -gap.min()), abs=2e-3)
    assert fd.report.mean_gap_mm == pytest.approx(gap.mean(), abs=2e-3)
    # the largest gap: the farthest the inner face stands off the arm, at least its vertices' distance
    from scipy.spatial import cKDTree

    vertex_gap = cKDTree(cloud).query(tube.reshape(-1, 3))[0].max()
    assert vertex_gap <= fd.report.max_gap_mm + 1e-9 and fd.report.max_gap_mm > 5.0
    # still developable within the budget, the sides no shorter than the length limit allows
    flat = p.flat_mm
    e = topo.edges
    strain = np.abs(np.linalg.norm(flat[e[:, 0]] - flat[e[:, 1]], axis=1)
                    / np.linalg.norm(p.folded_mm[e[:, 0]] - p.folded_mm[e[:, 1]], axis=1) - 1)
    assert strain.max() <= FLAT_STRAIN_BUDGET
    sides = np.linalg.norm(np.roll(tube, -1, axis=1) - tube, axis=-1)
    designed = np.linalg.norm(np.roll(fd.res.vertices_mm, -1, axis=1) - fd.res.vertices_mm, axis=-1)
    assert sides.min() >= min(20.0, designed.min()) - 0.5
    assert fd.offset_mm >= 0.0 and fd.pattern.max_fold_deviation_mm < 10.0


def test_the_map_shows_presses_and_gapes(fitted):
    name, E, S, cloud, fd, fopts = fitted
    arm = Arm.from_cloud(cloud, E)
    V, F, value = gap_map(fd.realised_mm, arm, steps=4)
    assert V.shape[1] == 3 and F.max() < len(V) and len(value) == len(V)
    assert value.max() == pytest.approx(fd.report.max_gap_mm, rel=0.05)
    assert value.min() >= -fd.report.protrusion_max_mm - 1e-9         # presses: the protrusion depths


def test_stage_records_the_fit(tmp_path):
    """design.json: the fit record, the realised vertices, the keys in the parameters."""
    from design.stage import run_design

    E = exact_stack(1.0, 1.0)
    (tmp_path / "ellipses.json").write_text(json.dumps({"ellipses": E.to_records()}))
    opts = {"select": "manual", "heights_mm": [30, 65, 105, 140, 190, 220, 250], "polygon_degree": 6,
            "weights": [10, 1], "clearance_mm": 4.0}
    d = run_design(tmp_path / "ellipses.json", tmp_path / "design", opts, figure=False)
    fit = d["fit"]
    assert d["parameters"]["clearance_mm"] == 4.0 and d["parameters"]["max_protrusion_mm"] == 0.5
    assert fit["arm"] == "ellipse stack" and fit["clearance_mm"] == 4.0 and fit["protrusion_ok"]
    assert abs(fit["mean_gap_mm"] - 4.0) <= 1.0 and fit["stack_offset_mm"] > 0.0
    fold = json.loads((tmp_path / "design" / "crease_pattern.fold").read_text())
    folded = np.array(fold["file_frames"][0]["vertices_coords"])
    topo = flat_topology(7, 6)
    np.testing.assert_allclose(np.array(d["realised_vertices_mm"]).reshape(-1, 3)[topo.vertex_folded], folded,
                               atol=1e-5)
    with pytest.raises(InputError, match=r"design\.clearance_mm: -2"):
        run_design(tmp_path / "ellipses.json", tmp_path / "bad", {**opts, "clearance_mm": -2}, figure=False)


def test_a_cloud_from_elsewhere_is_one_clear_error():
    E = exact_stack(1.0, 1.0)
    far = np.random.default_rng(0).uniform(-10, 10, (100, 3)) + [0, 0, 1000]
    with pytest.raises(InputError, match=r"^the arm cloud \(cloud, \d+ body points\) has no point within the "
                                         r"orthosis' heights 30 to 250 mm; expected the cloud of the same case"):
        fit_design(E.subset([30, 140, 250]), DesignOptions(polygon_degree=5), Arm.from_cloud(far, E), FitOptions())
