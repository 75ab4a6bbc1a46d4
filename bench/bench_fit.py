"""The fit's point-to-tube queries: compiled kernels (design._mesh_kernel) vs their NumPy reference.

    .venv/bin/python bench/bench_fit.py                     # 6 designs of the bundled arm's Table 1 grid
    .venv/bin/python bench/bench_fit.py --designs 12 --ellipses results/synthetic_arm/ellipses.json

For each design drawn (fixed seed) from the Table 1 grid of the ellipse stack (default: the
bundled arm's exact ellipses), both sides answer the two queries design.fit.signed_gap makes
of every arm point (design.fit.Arm.from_stack, one point per mm): the nearest face, its
distance and foot point (design.fit.nearest_on_mesh vs design._mesh_reference.nearest_on_mesh_numpy)
and the crossings of the horizontal ray with the tube (design.fit._crossings vs
design._mesh_reference.crossings_numpy).  Interleaved (ours, reference, ours, ...), best of
--repeats each, CPU time of this process, one BLAS thread.  Prints both, the ratio, and the
agreement: largest distance difference, and crossings equal everywhere.  Exit status 1 when
they disagree (distances beyond 1e-9 mm or a crossing count).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

threadpool_limits(limits=1)        # one BLAS thread for both sides

GROUND_TRUTH = REPO / "data" / "synthetic_arm" / "ground_truth.json"


def _best_cpu(fn, args: tuple, repeats: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn(*args)
        best = min(best, time.process_time() - t0)
    return best, out


def main() -> int:
    from design import _mesh_kernel
    from design._mesh_reference import crossings_numpy, nearest_on_mesh_numpy
    from design.ellipse_set import EllipseSet
    from design.fit import Arm, _crossings, _ray_heights, nearest_on_mesh, tube_triangles
    from design.optimize import optimize_design
    from design.sweep import design_options
    from design.sweep_grid import SweepGrid, SweepOptions

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ellipses", help="ellipses.json (default: the bundled arm's ground truth)")
    p.add_argument("--designs", type=int, default=6, help="designs to measure against")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    if args.ellipses:
        E, name = EllipseSet.from_json(args.ellipses), args.ellipses
    else:
        E = EllipseSet.from_records(json.loads(GROUND_TRUTH.read_text())["ellipses"], source=str(GROUND_TRUTH))
        name = str(GROUND_TRUTH.relative_to(REPO))
    arm = Arm.from_stack(E)
    pts = arm.fit_points
    opts = SweepOptions()
    grid = SweepGrid(E.heights_mm, opts)
    rng = np.random.default_rng(args.seed)
    _mesh_kernel.warm()

    t_ours = t_ref = 0.0
    worst_dist, crossings_equal, faces_total = 0.0, True, 0
    for k in rng.choice(grid.n_designs, size=args.designs, replace=False):
        spec = grid.design(int(k))
        V = optimize_design(E.take(list(spec.subset_idx)), design_options(spec, opts)).vertices_mm
        tri = tube_triangles(V)
        faces_total += len(tri)
        ray = np.column_stack([pts[:, :2], _ray_heights(pts[:, 2], tri)])
        t_near, (d_ours, _, _) = _best_cpu(nearest_on_mesh, (pts, tri), args.repeats)
        t_near_ref, (d_ref, _, _) = _best_cpu(nearest_on_mesh_numpy, (pts, tri), args.repeats)
        t_cross, c_ours = _best_cpu(_crossings, (ray, tri), args.repeats)
        t_cross_ref, c_ref = _best_cpu(crossings_numpy, (ray, tri), args.repeats)
        t_ours += t_near + t_cross
        t_ref += t_near_ref + t_cross_ref
        worst_dist = max(worst_dist, float(np.abs(d_ours - d_ref).max()))
        crossings_equal &= bool(np.array_equal(c_ours, c_ref))
        print(f"  design {int(k)} (zeta {spec.zeta}, n {spec.polygon_degree}, {len(tri)} faces): "
              f"nearest {1e3 * t_near:.1f} vs {1e3 * t_near_ref:.1f} ms, "
              f"crossings {1e3 * t_cross:.1f} vs {1e3 * t_cross_ref:.1f} ms", flush=True)
    n = args.designs
    print(f"ellipses: {name}; {len(pts)} arm points against {n} designs ({faces_total / n:.0f} faces on average)")
    print(f"ours (compiled, design._mesh_kernel): {1e3 * t_ours / n:.1f} ms CPU a design (both queries)")
    print(f"reference (NumPy, design._mesh_reference): {1e3 * t_ref / n:.1f} ms CPU a design")
    print(f"ratio (reference / ours): {t_ref / t_ours:.1f}x")
    ok = worst_dist <= 1e-9 and crossings_equal
    print(f"agreement: largest distance difference {worst_dist:.2e} mm; crossings equal: {crossings_equal} "
          f"-> {'agree' if ok else 'DISAGREE'} (exit status {0 if ok else 1})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
