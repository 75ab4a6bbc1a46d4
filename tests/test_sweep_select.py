"""Selection metrics, surface probe, filter, score, branch and bound, determinism."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from design.ellipse_set import EllipseSet
from design.select import SurfaceProbe, geometry_metrics, select
from design.sweep_grid import SweepOptions
from pipeline.errors import InputError


def rings(a, b, theta, heights):
    h = np.asarray(heights, float)
    k = len(h)
    return EllipseSet(h, np.c_[np.zeros(k), np.zeros(k), h], np.full(k, theta) if np.ndim(theta) == 0 else theta,
                      np.full(k, a), np.full(k, b))


def tangent_polygons(r, phi):
    """World vertices (ζ, n, 3) of tangent polygons with eccentric angles phi (ζ, n)."""
    from design.yoshimura import polygon_vertices

    return polygon_vertices(np.asarray(phi, float), r)


def staggered_phi(zeta, n, extra_turn=0.0):
    """Evenly spaced tangents, each ring half a step on (the Yoshimura stagger), plus extra_turn per ring."""
    c = np.arange(zeta)[:, None]
    return 2 * np.pi * np.arange(n)[None, :] / n + c * (np.pi / n + extra_turn)


def test_regular_staggered_circles_are_clean():
    r = rings(30, 30, 0.0, [30, 70, 110, 150])
    m = geometry_metrics(tangent_polygons(r, staggered_phi(4, 6)), r)
    assert m["twist_deg"] == pytest.approx(0, abs=1e-9)
    assert m["spike_excess"] == pytest.approx(0, abs=1e-12)
    assert m["concave_share"] == 0 and m["max_concave_deg"] == pytest.approx(0, abs=1e-9)
    assert m["spacing_cv"] == pytest.approx(0)
    assert m["sharpest_corner_deg"] == pytest.approx(120)
    assert m["spike_mm"] == pytest.approx(30 / math.cos(math.pi / 6) - 30)


def test_twist_is_the_band_rotation_beyond_the_ellipse_rotation():
    circles = rings(30, 30, 0.0, [30, 70, 110])
    m = geometry_metrics(tangent_polygons(circles, staggered_phi(3, 6, np.deg2rad(8))), circles)
    assert m["twist_deg"] == pytest.approx(8, abs=1e-6)
    # elongated ellipses turning by 8 deg a ring, polygons turning with them: no twist
    theta = np.deg2rad([0.0, 8.0, 16.0])
    turning = rings(40, 25, theta, [30, 70, 110])
    m = geometry_metrics(tangent_polygons(turning, staggered_phi(3, 6)), turning)
    assert m["twist_deg"] < 1e-6
    # ... a polygon that stays put while those ellipses turn is within [0, 8] deg too
    still = rings(40, 25, 0.0, [30, 70, 110])
    m_still = geometry_metrics(tangent_polygons(still, staggered_phi(3, 6)), turning)
    assert m_still["twist_deg"] < 1e-6
    # ... but polygons turned 20 deg a ring against them (-12 deg in the world) twist by 12 deg
    against = geometry_metrics(tangent_polygons(turning, staggered_phi(3, 6, np.deg2rad(-20))), turning)
    assert against["twist_deg"] == pytest.approx(12, abs=0.5)


def test_spike_excess_measures_the_largest_gap():
    r = rings(30, 20, 0.3, [30, 70])
    phi = np.tile(np.deg2rad([0, 50, 100, 150, 240, 300]), (2, 1))   # largest gap 90 deg, n = 6
    m = geometry_metrics(tangent_polygons(r, phi), r)
    assert m["spike_excess"] == pytest.approx(math.cos(math.pi / 6) / math.cos(math.radians(45)) - 1)


def test_dented_vertex_makes_concave_folds():
    r = rings(30, 30, 0.0, [30, 70, 110])
    P = tangent_polygons(r, staggered_phi(3, 6))
    P[1, 2, :2] *= 0.4                      # push one middle-ring vertex inside its ring's chord
    m = geometry_metrics(P, r)
    assert m["concave_share"] == pytest.approx(4 / 24) and m["max_concave_deg"] > 5   # 4 of 24 zig-zag folds


def test_spacing_cv():
    r = rings(30, 30, 0.0, [30, 60, 150])
    m = geometry_metrics(tangent_polygons(r, staggered_phi(3, 5)), r)
    assert m["spacing_cv"] == pytest.approx(np.std([30, 90]) / 60)


def cylinder_cloud(radius, z0=30, z1=150, nz=60, nt=90):
    t = np.linspace(0, 2 * np.pi, nt, endpoint=False)
    z = np.linspace(z0, z1, nz)
    T, Z = np.meshgrid(t, z)
    return np.c_[radius * np.cos(T).ravel(), radius * np.sin(T).ravel(), Z.ravel()]


def test_surface_probe_inside_outside_and_against_raycasting():
    r = rings(30, 30, 0.0, [30, 70, 110, 150])
    P = tangent_polygons(r, staggered_phi(4, 8))
    inner = SurfaceProbe(cylinder_cloud(29.0), max_points=3000)
    m = inner.metrics(P)
    assert m["protrusion_share"] == 0 and m["surface_points"] > 1000
    assert 1.0 < m["surface_distance_mm"] < 30 / math.cos(math.pi / 8) - 29 + 1e-9
    ref = inner.metrics_raycast(P)
    assert ref["protrusion_share"] == 0
    assert m["surface_distance_mm"] == pytest.approx(ref["surface_distance_mm"], rel=0.05)
    assert m["surface_distance_mm"] >= ref["surface_distance_mm"] - 1e-3        # in-plane distance bounds 3D
    outer = SurfaceProbe(cylinder_cloud(40.0), max_points=3000)
    assert outer.metrics(P)["protrusion_share"] == 1.0
    assert outer.metrics_raycast(P)["protrusion_share"] == 1.0


def test_surface_probe_distance_is_exact_on_the_ring_planes():
    """On an inner ring's plane the tube's section is that ring's tangent polygon, and a point inside
    a convex polygon lies min_k (h_k - q . n_k) from its boundary (edge lines n . x = h, n outward):
    the probe's mean distance of points on a circle of radius 29 in those planes, exactly."""
    r = rings(30, 30, 0.0, [30, 70, 110, 150])
    P = tangent_polygons(r, staggered_phi(4, 8))
    t = np.linspace(0, 2 * np.pi, 90, endpoint=False) + 0.01
    cloud = np.vstack([np.c_[29 * np.cos(t), 29 * np.sin(t), np.full(90, z)] for z in (70.0, 110.0)])
    m = SurfaceProbe(cloud, max_points=3000, voxel_mm=0).metrics(P)
    exact = []
    for c in (1, 2):
        V = P[c, :, :2]
        e = np.roll(V, -1, axis=0) - V
        n = np.c_[e[:, 1], -e[:, 0]] / np.linalg.norm(e, axis=1)[:, None]
        n *= np.sign(np.einsum("ij,ij->i", n, V))[:, None]                  # outward (centre at the origin)
        h = np.einsum("ij,ij->i", n, V)
        assert np.allclose(h, 30.0)                                          # tangent to the circle r = 30
        q = cloud[cloud[:, 2] == r.heights_mm[c], :2]
        exact.append((h[None, :] - q @ n.T).min(axis=1))
    exact = np.concatenate(exact)
    assert m["surface_points"] == 180 and m["protrusion_share"] == 0.0
    assert m["surface_distance_mm"] == pytest.approx(exact.mean(), abs=1e-4)    # float32 sections
    assert 30 - 29 < exact.mean() < 30 / math.cos(math.pi / 8) - 29


def table(n_rows=40, seed=0):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({
        "design_id": np.arange(n_rows), "zeta": rng.choice([5, 6, 7], n_rows),
        "heights_mm": "30.0;100.0;250.0", "polygon_degree": 5, "w_length": 10.0, "w_developability": 1.0,
        "mean_length_violation_mm": rng.uniform(0, 0.8, n_rows), "mean_developability_violation_deg": rng.uniform(0, 1.5, n_rows),
        "twist_deg": rng.uniform(0, 40, n_rows), "spike_excess": rng.uniform(0, 0.5, n_rows),
        "concave_share": rng.uniform(0, 0.1, n_rows), "spacing_cv": rng.uniform(0, 0.6, n_rows),
        "surface_distance_mm": rng.uniform(1, 4, n_rows), "protrusion_share": rng.uniform(0, 0.1, n_rows),
        "max_developability_violation_deg": rng.uniform(0, 3, n_rows),
        "max_valley_fold_deg": rng.uniform(10, 60, n_rows), "max_mountain_fold_deg": rng.uniform(40, 150, n_rows),
        "spike_mm": rng.uniform(10, 40, n_rows), "error": ""})


def utilisation(valley_deg, mountain_deg, w=6.0, h=1.0, tension=2.2 / 4, compression=0.25):
    """The membrane hinge by hand (mechanics/hinge.py docstring): the largest share of an
    allowable at crease width w: mountain tension h|ψ|/w, valley compression h ψ/w, collision 2 h tan(ψ/2)/w."""
    v, m = np.radians(valley_deg), np.radians(mountain_deg)
    return np.maximum.reduce([h * m / w / tension, h * v / w / compression, 2 * h * np.tan(v / 2) / w])


def test_select_ranks_by_the_documented_score_and_is_deterministic():
    df = table()
    opts = SweepOptions(runners_up=3, max_crease_width_mm=6.0, fabrication={"hinge": "membrane"})
    sel, out = select(df, opts, {})
    mask = (df.mean_length_violation_mm <= 0.5) & (df.mean_developability_violation_deg <= 1.0)
    cand = df[mask].assign(crease_utilisation=lambda t: utilisation(t.max_valley_fold_deg, t.max_mountain_fold_deg))
    # no stiffness estimate here (no callback): wrist_rotation_deg has no values and is dropped, named
    present = {m: s for m, s in opts.score.items() if s["weight"] > 0 and m in cand}
    assert sel["dropped_metrics"] == ["wrist_rotation_deg"]
    brute = sum(s["weight"] * cand[m].to_numpy() / s["scale"] for m, s in present.items())
    order = np.lexsort((cand.design_id.to_numpy(), np.round(brute, 9)))
    want = cand.design_id.to_numpy()[order[:4]].tolist()
    assert [sel["winner"]["design_id"]] + [r["design_id"] for r in sel["runners_up"]] == want
    assert sel["winner"]["score"] == pytest.approx(brute[order[0]], abs=1e-8)
    assert sum(sel["winner"]["score_terms"].values()) == pytest.approx(sel["winner"]["score"], abs=1e-6)
    assert sel["counts"]["passed"] == int(mask.sum())
    assert out.loc[mask, "rank"].sort_values().tolist() == list(range(1, int(mask.sum()) + 1))
    assert out.loc[~mask, "rank"].isna().all() and out.loc[out.design_id == want[0], "rank"].item() == 1
    assert "winner" in sel["explanation"] and "runner-up" in sel["explanation"]
    # each weight halved and doubled
    assert sel["stability"]["perturbations"] == 2 * len(present)
    sel2, _ = select(df.sample(frac=1, random_state=1), opts, {})   # row order does not matter
    assert sel2["winner"] == sel["winner"] and sel2["runners_up"] == sel["runners_up"]


def test_ties_go_to_the_lowest_design_id_and_missing_metrics_are_dropped():
    df = table(6).drop(columns=["surface_distance_mm", "protrusion_share"])
    df[["mean_length_violation_mm", "mean_developability_violation_deg", "twist_deg", "spike_excess",
        "concave_share", "spacing_cv", "max_developability_violation_deg", "spike_mm"]] = 0.1
    df[["max_valley_fold_deg", "max_mountain_fold_deg"]] = (20.0, 60.0)
    df["design_id"] = [9, 4, 7, 2, 8, 5]
    sel, _ = select(df, SweepOptions(), {})
    assert sel["winner"]["design_id"] == 2
    assert [r["design_id"] for r in sel["runners_up"]] == [4, 5, 7, 8]
    assert set(sel["dropped_metrics"]) == {"surface_distance_mm", "protrusion_share", "wrist_rotation_deg"}


def test_a_missing_value_counts_as_the_worst():
    df = table(8)
    df[["mean_length_violation_mm", "mean_developability_violation_deg"]] = 0.0
    best = int(df.assign(s=df.twist_deg).s.idxmin())
    df.loc[:, ["spike_excess", "concave_share", "spacing_cv", "surface_distance_mm", "protrusion_share",
               "max_developability_violation_deg"]] = 0.1
    df[["max_valley_fold_deg", "max_mountain_fold_deg"]] = (20.0, 60.0)
    df.loc[best, "twist_deg"] = np.nan                       # the would-be winner lacks its twist
    sel, _ = select(df, SweepOptions(), {})
    assert sel["winner"]["design_id"] != best


def test_nothing_passes_the_filter():
    df = table(5)
    df["mean_developability_violation_deg"] = 5.0
    sel, out = select(df, SweepOptions(), {})
    assert sel["winner"] is None and sel["runners_up"] == []
    assert "No design" in sel["explanation"] and not out.passes_filter.any()


def test_crease_metrics_match_the_hinge_by_hand_and_the_worst_crease():
    """Width needed and margin from the two largest folds equal the hinge model by hand, and the
    extremes over every crease of a real design (the model is monotone in |ψ| per sense)."""
    from design.optimize import DesignOptions, optimize_design
    from design.ellipse_set import demo_forearm
    from design.select import crease_metrics
    from design.unfold import crease_fold_angles_deg
    from mechanics.hinge import HingeSpec, crease_width_needed_mm, margin

    spec = HingeSpec.from_fabrication({"hinge": "membrane"})
    cm = crease_metrics(np.array([30.0, 50.0]), np.array([140.0, 60.0]), spec, 6.0)
    # 140° mountain: h |ψ| / (2.2 / 4) = 4.443 mm; 50° valley: h ψ / 0.25 = 3.491 mm; 60° mountain: below 3 mm
    np.testing.assert_allclose(cm["crease_width_needed_mm"], [np.radians(140) / 0.55, np.radians(50) / 0.25], rtol=1e-12)
    np.testing.assert_allclose(cm["crease_utilisation"], utilisation(np.array([30.0, 50.0]), np.array([140.0, 60.0])),
                               rtol=1e-12)
    np.testing.assert_allclose(cm["crease_margin"], 1 - cm["crease_utilisation"], rtol=1e-12)
    full = HingeSpec.from_fabrication({"hinge": "full"})             # the whole 3 mm thickness bends: 3x as wide
    assert crease_metrics(30.0, 140.0, full, 6.0)["crease_width_needed_mm"] == pytest.approx(3 * np.radians(140) / 0.55)
    assert crease_metrics(30.0, 140.0, full, 6.0)["crease_margin"] == pytest.approx(1 - 3 * np.radians(140) / 0.55 / 6)
    assert np.isnan(crease_metrics(np.nan, 10.0, spec, 6.0)["crease_width_needed_mm"])
    rings = demo_forearm().subset([30, 65, 105, 140, 190, 220, 250])
    psi = crease_fold_angles_deg(optimize_design(rings, DesignOptions(polygon_degree=5)).vertices_mm)
    got = crease_metrics(psi.max(), -psi.min(), spec, 6.0)
    assert got["crease_width_needed_mm"] == pytest.approx(crease_width_needed_mm(psi, spec).max(), rel=1e-12)
    assert got["crease_margin"] == pytest.approx(margin(psi, 6.0, spec).min(), rel=1e-12)


def test_filter_drops_designs_whose_creases_need_more_than_the_max_width():
    df = table(30, seed=3)
    df[["mean_length_violation_mm", "mean_developability_violation_deg"]] = 0.0
    df["max_valley_fold_deg"] = 20.0
    df["max_mountain_fold_deg"] = np.linspace(60, 179, 30)
    opts = SweepOptions(max_crease_width_mm=4.0, fabrication={"hinge": "membrane"})
    sel, out = select(df, opts, {})
    need = np.maximum(np.radians(df.max_mountain_fold_deg) / 0.55, 3.0)      # default membrane hinge
    np.testing.assert_allclose(out.crease_width_needed_mm, need, rtol=1e-12)
    assert out.passes_filter.tolist() == (need <= 4.0).tolist() and 0 < out.passes_filter.sum() < 30
    assert out.passes_filter.tolist() == (out.crease_margin >= 0).tolist()      # the margin at the limit
    np.testing.assert_allclose(out.crease_margin, 1 - np.radians(df.max_mountain_fold_deg) / 0.55 / 4.0, rtol=1e-12)
    assert sel["counts"]["passed_paper_filter"] == 30 and sel["counts"]["passed"] == int((need <= 4.0).sum())
    assert sel["winner"]["metrics"]["crease_width_needed_mm"] <= 4.0
    assert sel["filter"]["max_crease_width_mm"] == 4.0 and sel["filter"]["hinge"]["kind"] == "membrane"
    assert "every crease within 4 mm wide under the membrane hinge" in sel["explanation"]
    # a full-thickness hinge (3 mm bends) needs three times the width: nothing passes at 4 mm
    sel, out = select(df, SweepOptions(max_crease_width_mm=4.0, fabrication={"hinge": "full"}), {})
    assert sel["winner"] is None and not out.passes_filter.any()


def test_when_nothing_passes_the_selection_says_why_and_the_value_it_suggests_lets_the_closest_through():
    df = table(30, seed=3)
    df[["mean_length_violation_mm", "mean_developability_violation_deg"]] = 0.0
    df.loc[df.index[:5], "mean_developability_violation_deg"] = 5.0          # five fail the paper's filter too
    df["max_valley_fold_deg"] = 20.0
    df["max_mountain_fold_deg"] = np.linspace(100, 179, 30)
    opts = SweepOptions(max_crease_width_mm=3.0, fabrication={"hinge": "membrane"})
    sel, out = select(df, opts, {})
    assert sel["winner"] is None
    rej = sel["rejections"]
    per = {r["test"]: r for r in rej["per_test"]}
    need = np.radians(df.max_mountain_fold_deg) / 0.55                      # membrane: all above 3 mm
    assert per["crease_width"]["failing"] == 30 and per["crease_width"]["only"] == 25
    assert per["mean_developability_violation"]["failing"] == 5 and per["mean_developability_violation"]["only"] == 0
    assert per["crease_width"]["closest_value"] == pytest.approx(need[5:].min(), abs=1e-3)
    assert rej["closest"][0]["design_id"] == int(df.design_id.iloc[5])      # the least folded that passes the rest
    line = next(c for c in rej["change"] if c.startswith("sweep.max_crease_width_mm"))
    suggested = float(line.split(":")[1].split()[0])
    assert "sweep.max_crease_width_mm" in sel["explanation"] and rej["summary"] in sel["explanation"]
    # the suggested width does let the closest design through
    sel2, out2 = select(df, SweepOptions(max_crease_width_mm=suggested, fabrication={"hinge": "membrane"}), {})
    assert sel2["winner"] is not None and out2.passes_filter.sum() >= 1
    assert bool(out2.passes_filter.iloc[5])


def test_realised_form_check_skips_a_winner_whose_real_creases_are_too_wide():
    """The sweep's angles are the designed form's; the best-scored candidates are checked on the realised one."""
    df = table(12, seed=5)
    df[["mean_length_violation_mm", "mean_developability_violation_deg"]] = 0.0
    df[["max_valley_fold_deg", "max_mountain_fold_deg"]] = (20.0, 100.0)
    opts = SweepOptions(runners_up=2, max_crease_width_mm=5.0, fabrication={"hinge": "membrane"})
    plain, _ = select(df, opts, {})
    first, second = plain["winner"]["design_id"], plain["runners_up"][0]["design_id"]
    seen = []

    def realise(k):                          # the first choice folds much further once realised: 5.7 mm
        seen.append(k)
        return {"max_valley_fold_deg": 20.0, "max_mountain_fold_deg": 179.0 if k == first else 101.0}

    sel, out = select(df, opts, {}, realise=realise)
    assert seen == [first, second] and sel["winner"]["design_id"] == second
    assert [c["ok"] for c in sel["realised_check"]["checked"]] == [False, True]
    assert sel["winner"]["realised"]["max_mountain_fold_deg"] == 101.0
    assert sel["winner"]["realised"]["crease_width_needed_mm"] == pytest.approx(max(3.0, np.radians(101) / 0.55))
    assert not out.loc[out.design_id == first, "passes_filter"].item()
    assert out.loc[out.design_id == second, "rank"].item() == 1
    assert out.loc[out.design_id == first, "realised_crease_width_mm"].item() == pytest.approx(np.radians(179) / 0.55)
    assert sel["counts"]["passed"] == 11 and f"dropped because theirs need more than 5 mm (design {first})" in sel["explanation"]


def test_fit_filter_drops_designs_that_cannot_reach_the_clearance():
    """A designed form already farther from the arm on average than clearance + 1 mm cannot reach it."""
    df = table(20, seed=7)
    df[["mean_length_violation_mm", "mean_developability_violation_deg"]] = 0.0
    df[["max_valley_fold_deg", "max_mountain_fold_deg"]] = (20.0, 60.0)
    df["surface_distance_mm"] = np.linspace(1.0, 6.0, 20)
    sel, out = select(df, SweepOptions(fit={"clearance_mm": 3.0}), {})
    assert out.passes_filter.tolist() == (df.surface_distance_mm <= 4.0).tolist()
    sel, out = select(df, SweepOptions(fit={"clearance_mm": 5.5}), {})
    assert out.passes_filter.all()
    with pytest.raises(InputError, match=r"^design\.clearance_mm: -1 is not accepted"):
        SweepOptions.from_dict({"fit": {"clearance_mm": -1}})


def test_realised_check_drops_a_fitted_form_that_presses_or_misses_the_clearance():
    df = table(12, seed=5)
    df[["mean_length_violation_mm", "mean_developability_violation_deg"]] = 0.0
    df[["max_valley_fold_deg", "max_mountain_fold_deg"]] = (20.0, 60.0)
    df["surface_distance_mm"] = 2.0
    opts = SweepOptions(runners_up=2, fit={"clearance_mm": 3.0, "max_protrusion_mm": 0.5})
    plain, _ = select(df, opts, {})
    order = [plain["winner"]["design_id"]] + [r["design_id"] for r in plain["runners_up"]]
    fits = {order[0]: (0.8, 3.1), order[1]: (0.1, 4.5), order[2]: (0.4, 3.9)}    # presses; loose; fits

    def realise(k):
        prot, mean = fits[k]
        return {"max_valley_fold_deg": 20.0, "max_mountain_fold_deg": 60.0, "protrusion_max_mm": prot,
                "mean_gap_mm": mean, "max_gap_mm": 20.0, "stack_offset_mm": 0.0}

    sel, out = select(df, opts, {}, realise=realise)
    checked = sel["realised_check"]["checked"]
    assert [c["design_id"] for c in checked] == order and [c["ok"] for c in checked] == [False, False, True]
    assert [c["crease_ok"] for c in checked] == [True, True, True] and [c["fit_ok"] for c in checked] == [False, False, True]
    assert sel["winner"]["design_id"] == order[2] and sel["winner"]["realised"]["protrusion_max_mm"] == 0.4
    assert not out.loc[out.design_id.isin(order[:2]), "passes_filter"].any()
    assert "2 better-scored design(s) were dropped because their fitted form presses into the arm" in sel["explanation"]
    assert "no arm point lies more than 0.40 mm outside its inner face (allowed 0.5 mm)" in sel["explanation"]


def test_surface_probe_voxels_are_the_row_unique_voxels():
    """SurfaceProbe's 1-D voxel keys give the voxel means np.unique(rows) gives, in the same order."""
    from design.select import SURFACE_VOXEL_MM, SurfaceProbe

    rng = np.random.default_rng(5)
    pts = rng.normal(0.0, 40.0, (30000, 3)) + np.array([-10.0, 5.0, 120.0])
    keys = np.floor(pts / SURFACE_VOXEL_MM).astype(np.int64)
    _, inv, cnt = np.unique(keys[:, ::-1], axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    means = np.stack([np.bincount(inv, pts[:, k]) for k in range(3)], axis=1) / cnt[:, None]
    means = means[np.lexsort((means[:, 1], means[:, 0], means[:, 2]))]
    assert np.array_equal(SurfaceProbe(pts, max_points=10 ** 6).points, means)


def test_the_sweep_probe_says_within_seconds_when_no_design_will_pass(caplog):
    """Shard 0 first evaluates a few designs of each (zeta, n) spread over the grid: with creases that
    can never be wide enough it warns before the sweep, naming the test and the key; with the default
    limit some pass and it only logs."""
    from design.ellipse_set import demo_forearm
    from design.sweep import probe_filter
    from design.sweep_grid import SweepGrid

    E = demo_forearm().subset([30, 65, 105, 140, 190, 220, 250])
    opts = SweepOptions(cuts=(5, 6), polygon_degrees=(5, 6), min_gap_mm=30.0)
    grid = SweepGrid(E.heights_mm, opts)
    assert probe_filter(E, grid, opts) is None                              # the default limit: some pass
    tight = SweepOptions(cuts=(5, 6), polygon_degrees=(5, 6), min_gap_mm=30.0, max_crease_width_mm=1.0)
    with caplog.at_level("WARNING", logger="orthosis.sweep"):
        rej = probe_filter(E, SweepGrid(E.heights_mm, tight), tight)
    assert rej is not None and rej["evaluated"] <= 3 * 2 * 2
    per = {r["test"]: r for r in rej["per_test"]}
    assert per["crease_width"]["failing"] == rej["evaluated"]
    assert "sweep probe: none of" in caplog.text and "sweep.max_crease_width_mm" in caplog.text
