"""The ellipse set E (§3.1): exact foot points, geometric fit, slicing, rejections, options, CLI.

Ground truth is analytic: points on known ellipses (rotated, off-centre, with
gaps, noise and outliers) and a smoothly varying elliptic cylinder sampled in
the ±band slabs around each height.  Ellipses are compared in the output
convention a >= b, theta in [0, pi).
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from pipeline.errors import InputError
from reconstruction import ellipse_fit as ef
from reconstruction.ellipses import EllipseOptions, Slicer, arc_coverage, fit_ellipse_set, mesh_section_points

from conftest import DATA

AXIS_TOL_NOISE_FREE_MM = 0.05   # semi-axis error allowed on noise-free points
TRUE = np.array([12.0, -7.0, 0.6, 38.0, 27.0])   # cx, cy, theta, a, b


def ring(p, n, rng, coverage=1.0, gaps=0, noise=0.0):
    """(n, 2) points on ellipse p over ``coverage`` of the eccentric angle with ``gaps`` holes."""
    cx, cy, th, a, b = p
    t = rng.uniform(0.0, 2.0 * np.pi * coverage, 4 * n)
    if gaps:
        holes = rng.uniform(0, 2.0 * np.pi * coverage, gaps)
        keep = np.all(np.abs(np.angle(np.exp(1j * (t[:, None] - holes[None, :])))) > 0.15, axis=1)
        t = t[keep]
    t = t[:n] + rng.uniform(0, 2 * np.pi)
    c, s = np.cos(th), np.sin(th)
    x, y = a * np.cos(t), b * np.sin(t)
    xy = np.column_stack((cx + c * x - s * y, cy + s * x + c * y))
    return xy + rng.normal(0.0, noise, xy.shape) if noise else xy


def angle_err(t1, t2):
    """Difference of two axis directions modulo pi, in [0, pi/2]."""
    d = np.mod(t1 - t2, np.pi)
    return min(d, np.pi - d)


def cylinder_truth(z):
    """Ellipse params (5, ...) of a smoothly varying elliptic cylinder at heights z (mm)."""
    z = np.asarray(z, dtype=float)
    return np.array([5 + 0.04 * (z - 30) + 2 * np.sin(z / 40), -3 + 0.02 * (z - 30),
                     0.3 + 0.002 * (z - 30), 32 + 0.05 * (z - 30) - 3 * np.sin(z / 50),
                     24 + 0.02 * (z - 30)])


def cylinder_cloud(n, rng, noise=0.0, zlim=(25.0, 255.0)):
    z = rng.uniform(*zlim, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    cx, cy, th, a, b = cylinder_truth(z)
    lx, ly = a * np.cos(phi), b * np.sin(phi)
    pts = np.column_stack((cx + np.cos(th) * lx - np.sin(th) * ly, cy + np.sin(th) * lx + np.cos(th) * ly, z))
    return pts + rng.normal(0, noise, pts.shape) if noise else pts


# ---------------------------------------------------------------- foot points
@pytest.mark.parametrize("a,b", [(40.0, 25.0), (25.0, 40.0), (30.0, 30.0), (50.0, 4.0)])
def test_foot_points_are_the_exact_nearest_points(a, b):
    rng = np.random.default_rng(1)
    u = np.vstack([rng.uniform(-2 * max(a, b), 2 * max(a, b), (1500, 2)),
                   rng.normal(0, 0.01, (50, 2)), [[0, 0], [0.3 * a, 0], [0, 0.2 * b], [0, 3 * b], [-a, 0]]])
    d, qx, qy, nx, ny = ef.foot_points(u[:, 0], u[:, 1], a, b)
    assert np.allclose((qx / a) ** 2 + (qy / b) ** 2, 1.0, atol=1e-12)
    assert np.allclose(qx + d * nx, u[:, 0], atol=1e-9) and np.allclose(qy + d * ny, u[:, 1], atol=1e-9)
    # never farther than the best of 100k samples of the ellipse, and at most their sampling error closer
    t = np.linspace(0, 2 * np.pi, 100_001)
    from scipy.spatial import cKDTree

    brute, _ = cKDTree(np.column_stack((a * np.cos(t), b * np.sin(t)))).query(u)
    assert np.all(np.abs(d) <= brute + 1e-9)
    assert np.all(brute - np.abs(d) <= 2e-3)   # half the 0.0032 mm sample spacing
    inside = (u[:, 0] / a) ** 2 + (u[:, 1] / b) ** 2 < 1
    assert np.all(d[inside] <= 0) and np.all(d[~inside] >= 0)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    xy_t = rng.uniform(-60, 60, (2, 200))
    p = np.array([[3.0, -2.0, 0.4, 40.0, 25.0], [-1.0, 5.0, 2.9, 31.0, 30.0]])   # two slices of 100 points
    counts = np.array([100, 100])
    d, jac = ef._evaluate(xy_t, counts, p)
    num = np.empty_like(jac)
    for k in range(5):
        e = np.zeros(5)
        e[k] = 1e-6
        num[k] = (ef._evaluate(xy_t, counts, p + e)[0] - ef._evaluate(xy_t, counts, p - e)[0]) / 2e-6
    assert np.max(np.abs(jac - num)) < 1e-6
    assert np.allclose(d[100:], ef.signed_distances(xy_t[:, 100:].T, p[1]))


def test_algebraic_starts_from_moments():
    rng = np.random.default_rng(20)
    circle = np.array([4.0, -6.0, 0.0, 25.0, 25.0])
    slices = [ring(TRUE, 300, rng), ring(TRUE, 300, rng, coverage=0.5), ring(circle, 200, rng)]
    pts, counts = ef._concat([np.column_stack((s, np.ones(len(s)))) for s in slices])
    mean, scale, mom = ef._moments(pts, ef._starts(counts), counts)
    direct, valid = ef._direct_starts(mean, scale, mom)
    assert valid.all()
    for p in direct[:2]:   # exact points: the direct fit is exact, also on a half arc
        assert np.allclose(p[[0, 1, 3, 4]], TRUE[[0, 1, 3, 4]], atol=1e-6) and angle_err(p[2], TRUE[2]) < 1e-8
    kasa = ef._circle_starts(mean, scale, mom)[2]
    assert np.allclose(kasa[:2], circle[:2], atol=1e-6) and np.allclose(kasa[3:], 25.0, rtol=0.011)


# ---------------------------------------------------------------- single-slice fits
def check(fit, p, axis_tol, centre_tol=None, theta_tol=None):
    centre_tol = axis_tol if centre_tol is None else centre_tol
    assert fit.a >= fit.b and 0.0 <= fit.theta < np.pi
    assert abs(fit.a - p[3]) <= axis_tol and abs(fit.b - p[4]) <= axis_tol, (fit.a - p[3], fit.b - p[4])
    assert np.all(np.abs(fit.center - p[:2]) <= centre_tol), fit.center - p[:2]
    assert angle_err(fit.theta, p[2]) <= (theta_tol if theta_tol is not None else axis_tol / p[3])


def test_noise_free_full_ring_is_exact():
    fit = ef.fit_ellipse(ring(TRUE, 800, np.random.default_rng(3)))
    check(fit, TRUE, 1e-6)
    assert fit.converged and fit.rms_mm < 1e-6 and fit.at_bound == ()


def test_convention_a_major_theta_in_0_pi():
    # b > a with theta beyond pi: reported as a >= b with theta of the major axis, modulo pi
    p = np.array([-40.0, 25.0, 3.9, 22.0, 35.0])
    fit = ef.fit_ellipse(ring(p, 600, np.random.default_rng(4)))
    canon = np.array([-40.0, 25.0, np.mod(3.9 + np.pi / 2, np.pi), 35.0, 22.0])
    check(fit, canon, 1e-6)


@pytest.mark.parametrize("coverage,gaps", [(0.6, 0), (0.6, 3), (1.0, 6), (0.75, 2)])
def test_partial_arcs_with_gaps_noise_free(coverage, gaps):
    rng = np.random.default_rng(5)
    xy = ring(TRUE, 1500, rng, coverage=coverage, gaps=gaps)
    fit = ef.fit_ellipse(xy)
    check(fit, TRUE, AXIS_TOL_NOISE_FREE_MM / 10)
    holes = gaps * 0.3 / (2 * np.pi)   # each gap removes 0.3 rad of eccentric angle (less where they overlap)
    assert coverage - holes - 0.05 <= arc_coverage(xy, fit.params) <= coverage + 0.03


def test_partial_arc_with_noise_stays_close():
    rng = np.random.default_rng(6)
    fit = ef.fit_ellipse(ring(TRUE, 2000, rng, coverage=0.6, gaps=2, noise=0.2))
    check(fit, TRUE, 0.15, theta_tol=0.01)


@pytest.mark.parametrize("kind", ["gross", "outward"])
def test_two_percent_outliers_are_ignored(kind):
    rng = np.random.default_rng(7)
    xy = ring(TRUE, 2000, rng, noise=0.2)
    k = len(xy) // 50
    if kind == "gross":   # anywhere in and around the section
        xy[:k] = rng.uniform(xy.min(0) - 10, xy.max(0) + 10, (k, 2))
    else:                 # one-sided, e.g. a sleeve or a finger tip in the band
        xy[:k] = TRUE[:2] + (xy[:k] - TRUE[:2]) * rng.uniform(1.1, 1.4, (k, 1))
    fit = ef.fit_ellipse(xy)
    check(fit, TRUE, 0.06, theta_tol=0.005)


def test_near_circle_and_small_slices():
    rng = np.random.default_rng(8)
    circle = np.array([1.0, 2.0, 0.0, 30.0, 30.0])
    fit = ef.fit_ellipse(ring(circle, 300, rng))
    assert abs(fit.a - 30) < 1e-6 and abs(fit.b - 30) < 1e-6 and fit.converged
    fit = ef.fit_ellipse(ring(TRUE, 12, rng))   # a dozen exact points determine the ellipse
    check(fit, TRUE, 1e-4)


def test_enclose_envelopes_the_points():
    rng = np.random.default_rng(9)
    xy = ring(TRUE, 2000, rng, noise=0.3)
    plain, wrap = ef.fit_ellipse(xy), ef.fit_ellipse(xy, enclose=True)
    assert 0.4 < plain.share_outside < 0.6
    assert wrap.share_outside < 0.1 and wrap.a > plain.a and wrap.b > plain.b
    d = ef.signed_distances(xy, wrap.params)
    out = d[d > ef.OUTSIDE_TOL_MM]
    assert wrap.share_outside == pytest.approx(len(out) / len(d))
    assert wrap.max_outside_mm == pytest.approx(out.max()) and wrap.p95_outside_mm <= wrap.max_outside_mm


def test_fit_is_deterministic_and_batching_changes_nothing():
    rng = np.random.default_rng(10)
    slices = [ring(TRUE, 3000, rng, coverage=0.8, noise=0.3), ring(TRUE, 50, rng),
              ring(TRUE * [1, 1, 1, 0.5, 0.5], 700, rng, coverage=0.55, noise=0.5)]
    slices[2][:20] += 15.0   # a few outliers make this one iterate longer
    f1, f2 = ef.fit_ellipse(slices[0]), ef.fit_ellipse(slices[0].copy())
    assert np.array_equal(f1.params, f2.params) and f1.rms_mm == f2.rms_mm
    batch = ef.fit_ellipses(slices)
    for xy, fb in zip(slices, batch):
        assert np.allclose(ef.fit_ellipse(xy).params, fb.params, rtol=0, atol=1e-9)


def test_large_slices_are_subsampled_then_polished_on_all_points():
    """A 6000-point slice is fitted on a subset, polished on POLISH_MAX_POINTS, summarised on all.

    Against the exact ellipse: over 20 noisy slices (noise sigma 0.3 mm) the RMS error of centre
    and semi-axes stays within 1.5 x sigma sqrt(2 / POLISH_MAX_POINTS) (the statistical error of a
    least-squares fit of that many points; exact for the centre of a circle): 0.0127 mm, measured
    0.010.  A fit that skipped the polish (MAX_FIT_POINTS points only) has ~0.023 and fails it.
    """
    rng = np.random.default_rng(17)
    xy = ring(TRUE, 6000, rng, noise=0.3)
    fit = ef.fit_ellipse(xy)
    assert fit.n_points == 6000
    full = ef.signed_distances(xy, fit.params)
    assert fit.rms_mm == pytest.approx(float(np.sqrt(np.mean(full ** 2))), rel=1e-12)

    def pooled_rms_error_mm() -> float:
        err = [ef.fit_ellipse(ring(TRUE, 6000, np.random.default_rng(100 + k), noise=0.3)).params - TRUE
               for k in range(20)]
        return float(np.sqrt(np.mean(np.square(np.array(err)[:, [0, 1, 3, 4]]))))

    bound = 1.5 * 0.3 * np.sqrt(2.0 / ef.POLISH_MAX_POINTS)
    assert pooled_rms_error_mm() <= bound
    old = ef.POLISH_MAX_POINTS
    try:
        ef.POLISH_MAX_POINTS = ef.MAX_FIT_POINTS          # the bound can fail: no polish beyond the subset
        assert pooled_rms_error_mm() > bound
    finally:
        ef.POLISH_MAX_POINTS = old


# ---------------------------------------------------------------- the set E
def test_set_on_a_tapering_cylinder_noise_free():
    pts = cylinder_cloud(100_000, np.random.default_rng(11))
    res = fit_ellipse_set(pts, EllipseOptions())
    assert len(res["ellipses"]) == 45 and res["rejected"] == []
    for e in res["ellipses"]:
        p = cylinder_truth(e["height_mm"])
        assert abs(e["a_mm"] - p[3]) <= AXIS_TOL_NOISE_FREE_MM and abs(e["b_mm"] - p[4]) <= AXIS_TOL_NOISE_FREE_MM
        assert np.hypot(e["center_mm"][0] - p[0], e["center_mm"][1] - p[1]) <= AXIS_TOL_NOISE_FREE_MM
        assert angle_err(e["theta_rad"], p[2]) < 0.005
        assert e["center_mm"][2] == e["height_mm"]
        for key in ("n_points", "rms_mm", "share_outside", "runtime_s", "max_outside_mm", "arc_coverage"):
            assert key in e
    assert [e["height_mm"] for e in res["ellipses"]] == list(np.arange(30.0, 250.1, 5.0))


def test_set_speed_smoke():
    """45 slices of ~2000 points: the bench/ script measures the 0.3 s target; this only catches regressions."""
    pts = cylinder_cloud(100_000, np.random.default_rng(12), noise=0.3)
    t0 = time.process_time()
    res = fit_ellipse_set(pts, EllipseOptions())
    assert time.process_time() - t0 < 2.0 and len(res["ellipses"]) == 45


def test_sparse_and_empty_slices_are_reported_and_left_out():
    rng = np.random.default_rng(13)
    pts = cylinder_cloud(60_000, rng)
    z = pts[:, 2]
    sparse = (np.abs(z - 100) <= 2) & (rng.uniform(size=len(z)) > 0.01)   # keeps ~1 % of H = 100
    pts = pts[~sparse & ~(np.abs(z - 150) <= 2.5)]                         # and nothing at H = 150
    res = fit_ellipse_set(pts, EllipseOptions(min_points=30))
    rejected = {r["height_mm"]: r for r in res["rejected"]}
    assert set(rejected) == {100.0, 150.0}
    assert "too few points" in rejected[100.0]["reason"] and rejected[150.0]["n_points"] == 0
    assert {e["height_mm"] for e in res["ellipses"]}.isdisjoint(rejected)
    assert len(res["ellipses"]) + len(res["rejected"]) == 45


def test_a_failed_fit_is_reported_and_left_out():
    rng = np.random.default_rng(14)
    good = cylinder_cloud(20_000, rng, zlim=(28, 42))
    line = np.column_stack((rng.uniform(-40, 40, 400), np.zeros(400), rng.uniform(48, 52, 400)))  # H = 50
    res = fit_ellipse_set(np.vstack((good, line)), EllipseOptions(from_mm=30, to_mm=50, step_mm=10))
    assert [e["height_mm"] for e in res["ellipses"]] == [30.0, 40.0]
    assert [r["height_mm"] for r in res["rejected"]] == [50.0]
    assert res["rejected"][0]["reason"].startswith("fit failed")


def test_slicer_band_is_inclusive_and_projected():
    pts = np.array([[0, 0, 28.0], [1, 1, 30.0], [2, 2, 32.0], [3, 3, 32.0001], [4, 4, 27.9999]])
    xy = Slicer(pts).xy(30.0, 2.0)
    assert xy.shape == (3, 2) and sorted(xy[:, 0]) == [0, 1, 2]


# ---------------------------------------------------------------- options
def test_options_defaults_and_heights():
    o = EllipseOptions.from_dict({"from_mm": 30, "to_mm": 250, "step_mm": 5, "band_mm": 2, "enclose": False})
    assert o == EllipseOptions() and len(o.heights_mm()) == 45
    fine = EllipseOptions.from_dict({"from_mm": 0, "to_mm": 0.3, "step_mm": 0.1})
    assert list(fine.heights_mm()) == [0, 0.1, 0.2, 0.3]


@pytest.mark.parametrize("bad,key", [
    ({"stepmm": 5}, "ellipses.stepmm"),
    ({"step_mm": 0}, "ellipses.step_mm"),
    ({"step_mm": -5}, "ellipses.step_mm"),
    ({"band_mm": 0}, "ellipses.band_mm"),
    ({"band_mm": "2"}, "ellipses.band_mm"),
    ({"from_mm": 260}, "ellipses.from_mm"),
    ({"to_mm": float("nan")}, "ellipses.to_mm"),
    ({"enclose": "yes"}, "ellipses.enclose"),
    ({"min_points": 3}, "ellipses.min_points"),
    ({"min_points": 30.5}, "ellipses.min_points"),
    ({"step_mm": 1e-6}, "ellipses.step_mm"),
])
def test_bad_options_raise_input_error_naming_the_key(bad, key):
    with pytest.raises(InputError, match=key.replace(".", r"\.")):
        EllipseOptions.from_dict(bad)


# ---------------------------------------------------------------- scan path: exact mesh sections
def elliptic_tube(nz=120, nphi=160, zlim=(20.0, 260.0)):
    """A closed-side triangle mesh of the cylinder of cylinder_truth: (V, 3), (F, 3)."""
    z = np.linspace(*zlim, nz)
    phi = np.linspace(0, 2 * np.pi, nphi, endpoint=False)
    cx, cy, th, a, b = (v[:, None] for v in cylinder_truth(z))
    lx, ly = a * np.cos(phi), b * np.sin(phi)
    x = cx + np.cos(th) * lx - np.sin(th) * ly
    y = cy + np.sin(th) * lx + np.cos(th) * ly
    verts = np.column_stack((x.ravel(), y.ravel(), np.repeat(z, nphi)))
    i, j = np.meshgrid(np.arange(nz - 1), np.arange(nphi), indexing="ij")
    v00, v01 = i * nphi + j, i * nphi + (j + 1) % nphi
    v10, v11 = v00 + nphi, v01 + nphi
    faces = np.vstack((np.column_stack((v00.ravel(), v01.ravel(), v11.ravel())),
                       np.column_stack((v00.ravel(), v11.ravel(), v10.ravel()))))
    return verts, faces


def test_scan_fit_matches_the_exact_cylinder():
    """Points sampled evenly on a 160-gon tube of the analytic cylinder: every ellipse within the
    noise-free target of the exact one (the polygon's sections lie within 0.011 mm of it)."""
    import trimesh

    verts, faces = elliptic_tube()
    mesh = trimesh.Trimesh(verts, faces, process=False)
    cloud = trimesh.sample.sample_surface_even(mesh, 120_000, seed=15)[0]
    res = fit_ellipse_set(cloud, EllipseOptions())
    assert len(res["ellipses"]) == 45
    for e in res["ellipses"]:
        p = cylinder_truth(e["height_mm"])
        assert abs(e["a_mm"] - p[3]) <= AXIS_TOL_NOISE_FREE_MM and abs(e["b_mm"] - p[4]) <= AXIS_TOL_NOISE_FREE_MM
        assert np.hypot(e["center_mm"][0] - p[0], e["center_mm"][1] - p[1]) <= AXIS_TOL_NOISE_FREE_MM
        assert angle_err(e["theta_rad"], p[2]) < 0.005


def test_mesh_section_points_lie_on_the_section():
    verts, faces = elliptic_tube()
    xy = mesh_section_points(verts, faces, 100.0, spacing_mm=0.5)
    p = cylinder_truth(100.0)
    assert len(xy) > 300
    assert np.max(np.abs(ef.signed_distances(xy, p))) < 0.05    # chord error of the 160-gon
    assert len(mesh_section_points(verts, faces, 500.0)) == 0


# ---------------------------------------------------------------- bundled dataset
@pytest.fixture(scope="module")
def bundled_body():
    """(vertices (V, 3), faces (F, 3), ground-truth ellipses) of the bundled arm's main body."""
    gt_path, mesh_path = DATA / "ground_truth.json", DATA / "arm_mesh.ply"
    if not (gt_path.is_file() and mesh_path.is_file()):
        pytest.skip(f"bundled dataset missing: {gt_path} / {mesh_path} (generate it with `make dataset`)")
    import trimesh

    gt = json.loads(gt_path.read_text())
    mesh = trimesh.load(mesh_path, process=False)
    f0, f1 = gt["mesh"]["parts"]["body"]["faces"]
    v0, v1 = gt["mesh"]["parts"]["body"]["vertices"]
    faces = np.asarray(mesh.faces[f0:f1])
    assert faces.min() >= v0 and faces.max() < v1   # the body is self-contained
    return np.asarray(mesh.vertices[v0:v1], dtype=float), faces - v0, gt["ellipses"]


def _errors(res, truth):
    by_h = {round(e["height_mm"], 6): e for e in truth}
    got = {round(e["height_mm"], 6): e for e in res["ellipses"]}
    assert set(got) == set(by_h), sorted(set(by_h) ^ set(got))
    return np.array([[got[h]["a_mm"] - t["a_mm"], got[h]["b_mm"] - t["b_mm"],
                      got[h]["center_mm"][0] - t["center_mm"][0], got[h]["center_mm"][1] - t["center_mm"][1],
                      angle_err(got[h]["theta_rad"], t["theta_rad"])] for h, t in by_h.items()])


def test_bundled_mesh_surface_samples_match_ground_truth(bundled_body):
    """Noise-free points sampled on the main body: every semi-axis within 0.05 mm of ground_truth.json."""
    import trimesh

    verts, faces, truth = bundled_body
    pts = trimesh.sample.sample_surface(trimesh.Trimesh(verts, faces, process=False), 300_000, seed=0)[0]
    err = _errors(fit_ellipse_set(pts, EllipseOptions()), truth)
    print(f"semi-axis error max {np.abs(err[:, :2]).max():.4f} mm, RMS {np.sqrt(np.mean(err[:, :2] ** 2)):.4f} mm; "
          f"centre max {np.abs(err[:, 2:4]).max():.4f} mm")
    assert np.abs(err[:, :2]).max() <= AXIS_TOL_NOISE_FREE_MM
    assert np.abs(err[:, 2:4]).max() <= AXIS_TOL_NOISE_FREE_MM
    assert np.all(err[:, 4] < 0.01)


def test_bundled_mesh_vertices_match_ground_truth(bundled_body):
    """The body's own vertices (512-gon rings at every height) give the sections almost exactly."""
    verts, _, truth = bundled_body
    err = _errors(fit_ellipse_set(verts, EllipseOptions()), truth)
    assert np.abs(err[:, :4]).max() <= 0.005


# ---------------------------------------------------------------- command line
def test_cli_writes_the_contract_and_figures(tmp_path):
    from orthosis.cli import main
    from pipeline.io import write_points_ply

    cloud = tmp_path / "cropped.ply"
    write_points_ply(cloud, cylinder_cloud(60_000, np.random.default_rng(16), noise=0.2, zlim=(25, 95)))
    out = tmp_path / "ellipses.json"
    opts = json.dumps({"from_mm": 30, "to_mm": 110, "step_mm": 10, "band_mm": 2, "enclose": True})
    rc = main(["ellipses", "--cloud", str(cloud), "--out", str(out), "--options", opts,
               "--figures-dir", str(tmp_path / "fig")])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert [e["height_mm"] for e in doc["ellipses"]] == [30, 40, 50, 60, 70, 80, 90]
    assert [r["height_mm"] for r in doc["rejected"]] == [100, 110]
    for e in doc["ellipses"]:
        assert {"height_mm", "center_mm", "theta_rad", "a_mm", "b_mm", "n_points", "rms_mm",
                "share_outside"} <= set(e)
        assert "runtime_s" not in e                # run times go to the log, not the artefact
        assert e["share_outside"] < 0.15
    for name in ("ellipses_cuts.png", "ellipses_stack.png"):
        assert (tmp_path / "fig" / name).stat().st_size > 10_000


def test_cli_bad_options_exit_2(tmp_path, capsys):
    from orthosis.cli import main

    rc = main(["ellipses", "--cloud", str(tmp_path / "x.ply"), "--out", str(tmp_path / "e.json"),
               "--options", '{"step_mm": 0}'])
    assert rc == 2 and "ellipses.step_mm" in capsys.readouterr().err
    rc = main(["ellipses", "--cloud", str(tmp_path / "x.ply"), "--out", str(tmp_path / "e.json"),
               "--options", "{not json"])
    assert rc == 2 and "--options" in capsys.readouterr().err
    assert not (tmp_path / "e.json").exists()
