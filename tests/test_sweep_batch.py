"""Batched sweep (design.optimize_batch, design.sweep_batch) against the per-design paths.

Two arms: the demo forearm (design.ellipse_set.demo_forearm) and the bundled synthetic arm's exact
ellipses (data/synthetic_arm/ground_truth.json), each with a cloud.  Checked:
- the batched rows equal design.sweep.evaluate_design's (optimize_design: the batched solver on a
  batch of one) in every column, to the bit, whatever the batch composition;
- the design stage's call (optimize_design) rebuilds the winner's tangent angles bit for bit;
- the per-design reference solver (optimize_design_reference) agrees within the tolerances
  docs/selection.md states, with identical filter decisions, winner and runners-up;
- a batch of BATCH_DESIGNS of the largest common size stays far below 2 GiB.
"""

from __future__ import annotations

import json
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from design.ellipse_set import EllipseSet, demo_forearm
from design.select import SurfaceProbe, select
from design.sweep import SHARD_COLUMNS, CellsAhead, evaluate_design, run_shard, write_rows, write_table
from design.sweep_batch import BATCH_DESIGNS, evaluate_designs
from design.sweep_grid import SweepGrid, SweepOptions

REPO = Path(__file__).resolve().parents[1]
# per-design reference vs batched solver: largest |difference| allowed per metric (docs/selection.md);
# objective_mm4 and spike_mm (a largest gap, up to tens of mm) relative to their value
TOLERANCES = {"mean_length_violation_mm": 1e-4, "max_length_violation_mm": 1e-4,
              "mean_developability_violation_deg": 1e-4, "max_developability_violation_deg": 1e-4,
              "min_side_mm": 1e-3, "objective_mm4": 1e-4, "twist_deg": 1e-2, "spike_excess": 1e-4,
              "spike_mm": 1e-4, "sharpest_corner_deg": 1e-3, "concave_share": 0.0, "spacing_cv": 0.0,
              "max_valley_fold_deg": 1e-2, "max_mountain_fold_deg": 1e-2, "surface_distance_mm": 1e-4,
              "protrusion_share": 0.0}
RELATIVE = ("objective_mm4", "spike_mm")


def _arm(name: str):
    if name == "demo":
        import sys

        sys.path.insert(0, str(REPO / "tests" / "slurm"))
        from synthetic_case import demo_cloud

        return demo_forearm(), demo_cloud()
    from pipeline.io import read_points_ply

    gt_path = REPO / "data" / "synthetic_arm" / "ground_truth.json"
    gt = json.loads(gt_path.read_text())
    body = gt["mesh"]["parts"]["body"]["vertices"]
    cloud = read_points_ply(gt_path.parent / gt["mesh"]["path"])["points"][body[0]:body[1]]
    return EllipseSet.from_records(gt["ellipses"], source=str(gt_path)), cloud


@pytest.fixture(scope="module", params=["demo", "bundled"])
def arm(request):
    ellipses, cloud = _arm(request.param)
    opts = SweepOptions(runners_up=4)
    grid = SweepGrid(ellipses.heights_mm, opts)
    probe = SurfaceProbe(cloud, opts.surface_max_points)
    ids = np.unique(np.linspace(0, grid.n_designs - 1, 300).round().astype(np.int64))
    specs = [grid.design(int(k)) for k in ids]
    rows = evaluate_designs(ellipses, specs, opts, probe)
    return {"name": request.param, "ellipses": ellipses, "opts": opts, "grid": grid, "probe": probe, "specs": specs,
            "rows": rows, "batched": pd.DataFrame(rows, columns=list(SHARD_COLUMNS))}


def _same(a: pd.DataFrame, b: pd.DataFrame) -> list[str]:
    """Columns (runtime aside) where two shard tables differ anywhere (NaN equals NaN)."""
    out = []
    for c in SHARD_COLUMNS:
        if c == "runtime_s":
            continue
        x, y = a[c].to_numpy(), b[c].to_numpy()
        eq = (x == y) | (pd.isna(x) & pd.isna(y)) if x.dtype.kind in "fO" else (x == y)
        if not np.all(eq):
            out.append(c)
    return out


def test_batched_rows_are_the_per_design_rows_bit_for_bit(arm):
    specs = arm["specs"][::7]                                  # the per-design path: about 45 designs
    per = pd.DataFrame([evaluate_design(arm["ellipses"], s, arm["opts"], arm["probe"]) for s in specs],
                       columns=list(SHARD_COLUMNS))
    bat = arm["batched"].set_index("design_id").loc[[s.design_id for s in specs]].reset_index()
    assert _same(per, bat) == []
    assert per["passes_filter"].sum() > 0.5 * len(per)        # surface metrics were compared too


def test_results_do_not_depend_on_the_batch(arm):
    rng = np.random.default_rng(7)
    specs = [arm["specs"][i] for i in rng.permutation(len(arm["specs"]))[:120]]
    small = pd.DataFrame(evaluate_designs(arm["ellipses"], specs, arm["opts"], arm["probe"], batch_designs=5),
                         columns=list(SHARD_COLUMNS)).sort_values("design_id").reset_index(drop=True)
    big = arm["batched"].set_index("design_id").loc[small["design_id"]].reset_index()
    assert _same(small, big) == []


def test_design_stage_rebuilds_the_winner_bit_for_bit(arm):
    from design.optimize import optimize_design, ring_batch
    from design.optimize_batch import optimize_batch
    from design.sweep import design_options

    sel, _ = select(arm["batched"], arm["opts"], {})
    win = arm["grid"].design(sel["winner"]["design_id"])
    ell, opts = arm["ellipses"], arm["opts"]
    group = [s for s in arm["specs"] if (s.zeta, s.polygon_degree) == (win.zeta, win.polygon_degree)]
    rings = [ell.take(list(s.subset_idx)) for s in group]
    dopts = [design_options(s, opts) for s in group]
    out = optimize_batch(ring_batch(rings, dopts), dopts[0].max_evaluations_per_cut, dopts[0].starts)
    k = [s.design_id for s in group].index(win.design_id)
    alone = optimize_design(ell.take(list(win.subset_idx)), design_options(win, opts))   # what the design stage runs
    assert np.array_equal(alone.phi_rad, out["phi_rad"][k])
    assert alone.metrics["objective"] == out["objective"][k]
    assert alone.metrics["mean_developability_violation_deg"] == sel["winner"]["metrics"]["mean_developability_violation_deg"]


def test_reference_solver_agrees_within_the_stated_tolerances(arm):
    ref = pd.DataFrame([evaluate_design(arm["ellipses"], s, arm["opts"], arm["probe"], solver="reference")
                        for s in arm["specs"]], columns=list(SHARD_COLUMNS))
    bat = arm["batched"]
    assert (ref["design_id"].to_numpy() == bat["design_id"].to_numpy()).all()
    scale = {c: np.maximum(1.0, np.abs(ref[c].to_numpy(float))) if c in RELATIVE else 1.0 for c in TOLERANCES}
    worst = {c: float(np.nanmax(np.abs(ref[c].to_numpy(float) - bat[c].to_numpy(float)) / scale[c])) for c in TOLERANCES}
    assert {c: v for c, v in worst.items() if v > TOLERANCES[c]} == {}, worst
    assert (ref["passes_filter"].to_numpy() == bat["passes_filter"].to_numpy()).all()
    sel_ref, df_ref = select(ref, arm["opts"], {})
    sel_bat, df_bat = select(bat, arm["opts"], {})
    assert (df_ref["passes_filter"].to_numpy() == df_bat["passes_filter"].to_numpy()).all()
    ids = lambda s: [s["winner"]["design_id"]] + [r["design_id"] for r in s["runners_up"]]  # noqa: E731
    assert ids(sel_ref) == ids(sel_bat) and len(ids(sel_bat)) == 5


def test_a_full_batch_stays_far_below_two_gib():
    ellipses, cloud = _arm("demo")
    opts = SweepOptions()
    grid = SweepGrid(ellipses.heights_mm, opts)
    ids = [k for k in range(grid.n_designs) if grid.design(k).zeta == 7 and grid.design(k).polygon_degree == 7]
    tracemalloc.start()
    try:
        df = run_shard(ellipses, opts, 0, 1, cloud_mm=cloud, ids=np.array(ids[:BATCH_DESIGNS]))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(df) == BATCH_DESIGNS and (df["error"] == "").all()
    assert peak < 512 * 2 ** 20, f"peak {peak / 2 ** 20:.0f} MiB"


_KERNEL_PROBE = r"""
import json, sys
import numpy as np
from design.ellipse_set import demo_forearm
from design.optimize import DesignOptions, optimize_design
from design.select import SurfaceProbe
from design.sweep_batch import surface_metrics
sys.path.insert(0, "tests/slurm")
from synthetic_case import demo_cloud
ell = demo_forearm()
out = []
for idx, n in (([0, 9, 18, 27, 36], 5), ([2, 8, 14, 20, 26, 32, 38, 44], 7)):
    res = optimize_design(ell.take(idx), DesignOptions(polygon_degree=n))
    surf = surface_metrics(SurfaceProbe(demo_cloud(), 3000), res.vertices_mm[None])[0]
    out.append({"phi": [float(x).hex() for x in res.phi_rad.ravel()], "evals": res.metrics["n_evaluations"],
                "surface": {k: float(v).hex() for k, v in surf.items()}})
print(json.dumps(out))
"""


@pytest.mark.slow
def test_compiled_kernels_are_deterministic_fresh_or_cached(tmp_path):
    """A fresh compile into an empty cache, a second process loading that cache and this process
    (the repository's cache) give the same numbers to the bit; the cache is written where numba is told."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    run = lambda: subprocess.run([sys.executable, "-c", _KERNEL_PROBE], cwd=REPO, env=env, capture_output=True,  # noqa: E731
                                 text=True, check=True, timeout=600).stdout
    fresh = json.loads(run())
    assert sorted(p.name.split("-")[0] for p in (tmp_path / "numba").rglob("*.nbi")) != []
    cached = json.loads(run())
    here = json.loads(subprocess.run([sys.executable, "-c", _KERNEL_PROBE], cwd=REPO, capture_output=True, text=True,
                                     check=True, timeout=600).stdout)
    assert fresh == cached == here
    assert all(r["evals"] > 3 for r in fresh)


def test_shard_csv_writer_writes_what_pandas_writes(arm, tmp_path):
    """write_rows (the shard's CSV writer, no pandas) against pandas' to_csv of the same rows, byte for byte:
    the real rows, and rows with a failed design (NaN metrics and flags: pandas then writes the
    int columns as floats), an error text with a comma and quotes, and infinities."""
    rows = [dict(r) for r in arm["rows"][:40]]
    failed = dict(rows[1], error='ValueError: rings 2, 3 "overlap"', passes_filter=False)
    failed.update({c: float("nan") for c in ("converged", "n_evaluations", "objective", "twist_deg")})
    odd = dict(rows[2], spike_mm=float("inf"), min_side_mm=-0.0, objective_mm4=1e-300, twist_deg=np.float64(1e16))
    for case in (rows, rows + [failed, odd]):
        write_rows(case, SHARD_COLUMNS, tmp_path / "ours.csv")
        write_table(pd.DataFrame(case, columns=list(SHARD_COLUMNS)), tmp_path / "pandas.csv")
        assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()


def test_a_shard_process_never_imports_pandas():
    """The shard's modules load pandas only when a function needs it (the gather's; ~0.3 s a process)."""
    import subprocess
    import sys

    code = ("import sys, design.sweep, design.sweep_batch, design.sweep_cli, design.optimize_batch; "
            "from design.sweep import shard_rows, write_rows; print('pandas' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_table_writer_writes_what_pandas_writes(tmp_path):
    """write_table's own writer against DataFrame.to_csv for every column type of a gathered table
    (NaN, infinities, -0.0, nullable Int64 and boolean with NA, strings with commas, quotes and
    newlines) and a column type it leaves to pandas (datetimes)."""
    df = pd.DataFrame({
        "design_id": np.arange(5, dtype=np.int64),
        "score": [0.1, float("nan"), float("inf"), -0.0, 1e-300],
        "passes_filter": [True, False, True, True, False],
        "converged": pd.array([True, pd.NA, False, True, True], dtype="boolean"),
        "rank": pd.array([1, pd.NA, 2, pd.NA, 3], dtype="Int64"),
        "heights_mm": ["30.0;60.0", "30.0;90.0", "", "1,2", 'say "x"'],
        "error": ["", "ValueError: a, b", "", "line\nbreak", ""],
    })
    for frame in (df, df.assign(when=pd.to_datetime(["2026-01-01"] * 5))):
        write_table(frame, tmp_path / "ours.csv")
        frame.to_csv(tmp_path / "pandas.csv", index=False)
        assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()


@pytest.mark.parametrize("p", [1, 7, 8, 129, 4119, 9000, 20000])
def test_batched_surface_summaries_are_the_per_design_ones_to_the_bit(p):
    from design.sweep_batch import _summaries

    rng = np.random.default_rng(p)
    dist = (rng.gamma(2.0, 3.0, (6, p)) * 10.0 ** rng.integers(-3, 3, (6, p))).astype(np.float32).astype(np.float64)
    outside = rng.random((6, p)) < np.array([0.0, 0.01, 0.3, 0.5, 0.9, 1.0])[:, None]
    assert _summaries(dist, outside) == [SurfaceProbe._summary(dist[j].copy(), outside[j].copy()) for j in range(6)]



def test_cells_formatted_ahead_are_used_only_for_unchanged_columns(tmp_path):
    """write_table with cells formatted ahead of a table's changes writes what to_csv writes: changed
    values (0.0 to -0.0 among them), a changed dtype, new columns and a dropped one all show."""
    rng = np.random.default_rng(2)
    before = pd.DataFrame({"a": rng.normal(size=50), "b": np.zeros(50), "c": np.arange(50, dtype=np.int64),
                           "d": rng.random(50) < 0.5, "gone": np.ones(50)})
    ahead = CellsAhead(before)
    ahead.start()
    after = before.drop(columns="gone").copy()
    after.loc[3, "b"] = -0.0
    after["c"] = after["c"].astype(float)
    after.loc[7, "d"] = not after.loc[7, "d"]
    after["score"] = rng.normal(size=50)
    write_table(after, tmp_path / "ours.csv", ahead)
    after.to_csv(tmp_path / "pandas.csv", index=False)
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()
    assert ahead.cells("a", after["a"]) is not None and ahead.cells("b", after["b"]) is None
