"""Benchmark: the sweep's reduced stiffness estimate against the sweep's own evaluation of the same
designs, side by side in this process, and against the FE of the case's printed design.

What it measures, on a finished case (default results/synthetic_arm, after `make run`):

* the baseline: design/sweep_batch.evaluate_designs (what a shard does for each design:
  optimisation, paper, geometry and fold metrics) on the ``--designs`` best-scored designs of
  sweep/selected.json's table (sweep/designs.csv, by rank);
* the estimate: design/stiffness_estimate.estimate_designs on the same designs (its own
  optimisation again, then mechanics/rbsm.py);
* the ratio estimate / evaluation time: what ranking by stiffness adds to the work the sweep
  already does on those designs;
* the case's printed design: the estimate against the stiffness stage's FE figures
  (fabrication/stiffness.json), the error docs/stiffness.md states.

    .venv/bin/python bench/bench_stiffness_estimate.py
    .venv/bin/python bench/bench_stiffness_estimate.py --case results/other_case --designs 128
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default=str(ROOT / "results" / "synthetic_arm"), help="a finished case's results folder")
    ap.add_argument("--designs", type=int, default=64, help="how many of the best-ranked designs")
    args = ap.parse_args()

    import pandas as pd

    from design.ellipse_set import EllipseSet
    from design.stiffness_estimate import estimate_designs, estimate_from_vertices
    from design.sweep_batch import evaluate_designs
    from design.sweep_grid import SweepGrid, SweepOptions
    from mechanics.hinge import HingeSpec

    case = Path(args.case)
    sel_path, table = case / "sweep" / "selected.json", case / "sweep" / "designs.csv"
    if not (sel_path.is_file() and table.is_file() and (case / "fabrication" / "stiffness.json").is_file()):
        sys.exit(f"error: {case}: not a finished case (sweep/selected.json, sweep/designs.csv, "
                 "fabrication/stiffness.json); run `make run` first")
    sel = json.loads(sel_path.read_text())
    opts = SweepOptions.from_dict(sel["source"]["options"])
    ellipses = EllipseSet.from_json(case / "ellipses.json")
    grid = SweepGrid(ellipses.heights_mm, opts)
    df = pd.read_csv(table)
    ids = df[df["rank"].notna()].sort_values("rank")["design_id"].astype(int).tolist()[: args.designs]
    specs = [grid.design(k) for k in ids]
    estimate_designs(ellipses, specs[:2], opts)              # warm: compiled kernels, first allocations
    t0 = time.perf_counter()
    evaluate_designs(ellipses, specs, opts)
    t_eval = time.perf_counter() - t0
    t0 = time.perf_counter()
    est = estimate_designs(ellipses, specs, opts)
    t_est = time.perf_counter() - t0
    rot = np.array([est[k]["wrist_rotation_deg"] for k in ids])
    print(f"case {case.name}: {len(ids)} best-ranked designs")
    print(f"baseline  sweep evaluation: {t_eval:.3f} s ({1e3 * t_eval / len(ids):.1f} ms a design)")
    print(f"estimate  reduced stiffness: {t_est:.3f} s ({1e3 * t_est / len(ids):.1f} ms a design); "
          f"wrist rotation {rot.min():.1f}-{rot.max():.1f}°")
    print(f"ratio estimate / evaluation time = {t_est / t_eval:.2f}")
    fe = json.loads((case / "fabrication" / "stiffness.json").read_text())
    design = json.loads((case / "design" / "design.json").read_text())
    spec = HingeSpec.from_fabrication(opts.fabrication)
    mine = estimate_from_vertices(np.asarray(design["vertices_mm"]), spec, opts.stiffness)
    cases = {c["name"]: c for c in fe["cases"]}
    fb = max(cases[c]["rotation_deg"] for c in ("flexion", "extension", "radial", "ulnar"))
    ft = max(cases[c]["rotation_deg"] for c in ("pronation", "supination"))
    print(f"printed design: estimate {mine['wrist_bending_deg']:.2f}° bending, {mine['wrist_torsion_deg']:.2f}° torsion; "
          f"FE {fb:.2f}°, {ft:.2f}°; ratio estimate / FE = {mine['wrist_bending_deg'] / fb:.3f} (bending), "
          f"{mine['wrist_torsion_deg'] / ft:.3f} (torsion)")


if __name__ == "__main__":
    main()
