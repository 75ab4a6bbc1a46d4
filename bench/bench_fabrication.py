"""Benchmark: crease pattern -> 3MF (fabrication stage) against a 10 s target on 2 cores.

No baseline: no other implementation of this step (crease pattern -> printable multi-material
3MF) is available to run here, so the figure is checked against a target only (median
"to 3MF" <= 10 s for every case); the exit status is 1 when any case misses it.

    .venv/bin/python bench/bench_fabrication.py [--fold FOLD --design DESIGN.json] [--repeat 3]

Without --fold it uses the paper-sized pattern of the tests (tests/fold_fixtures.py: ζ = 7 rings
at the paper's cut heights, n = 5, around a 40 x 30 mm elliptic cylinder, developed and written
by the design code) plus a synthetic thumb crossing it, and also every
results/*/design/crease_pattern.fold it finds.  Times: "to 3MF" = read FOLD, fold check,
thumb hole, closure, embodiment, folded-solid check, placement, 3MF written and read back
strictly (the first run in a process includes importing trimesh/manifold3d/lib3mf); "total"
adds STLs, ticket and (with --render) the PNGs.  The fold check and the folded-solid check
are also reported on their own.
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))      # fold_fixtures: the tests' crease pattern, built by the design code

TARGET_S = 10.0
HEIGHTS_MM = (30.0, 65.0, 105.0, 140.0, 190.0, 220.0, 250.0)     # the paper's chosen design
CROP = {"base_mm": 30.0, "planes": [{"name": "fingers", "point_mm": [0, 0, 262], "normal": [0, 0, 1]},
                                    {"name": "thumb", "point_mm": [40, 0, 200], "normal": [0.8, 0, 0.6]}]}


def synthetic_inputs(folder: Path) -> dict:
    from design.fold_file import write_fold
    from fold_fixtures import yoshimura_pattern
    from pipeline.io import write_json, write_points_ply

    write_fold(folder / "crease_pattern.fold", yoshimura_pattern(n=5, heights_mm=HEIGHTS_MM, a_mm=40.0, b_mm=30.0))
    write_json(folder / "design.json", {"parameters": {"heights_mm": list(HEIGHTS_MM), "polygon_degree": 5},
                                        "metrics": {}})
    rng = np.random.default_rng(0)
    t, z = rng.uniform(0, 2 * np.pi, 60000), rng.uniform(0, 270, 60000)
    arm = np.column_stack([40 * np.cos(t), 30 * np.sin(t), z])
    d = np.array([0.8, 0.0, 0.6])
    e1, e2 = np.array([0.0, 1.0, 0.0]), np.cross(d, [0.0, 1.0, 0.0])
    s, a = rng.uniform(-10, 60, 8000), rng.uniform(0, 2 * np.pi, 8000)
    thumb = np.array([40.0, 0.0, 200.0]) + np.outer(s, d) + 10 * (np.outer(np.cos(a), e1) + np.outer(np.sin(a), e2))
    write_points_ply(folder / "points.ply", np.concatenate([arm, thumb]))
    return {"name": "fixture zeta=7 n=5 + thumb", "fold": folder / "crease_pattern.fold",
            "design": folder / "design.json", "points": folder / "points.ply", "crop": CROP}


def bench(case: dict, repeat: int, render: bool) -> dict:
    from fabrication.fold_check import crease_widths, fold_check
    from design.fold_file import read_fold
    from fabrication.stage import FabricationOptions, run_fabrication

    to_3mf, total, folded, check = [], [], [], []
    opts = FabricationOptions.from_dict({})
    spec, pattern = opts.hinge_spec(), read_fold(case["fold"])
    for _ in range(repeat):
        t0 = time.perf_counter()      # fold check alone: hinge widths and strains of every crease
        fold_check(pattern, spec, crease_widths(pattern, spec)[0], 2.2, 4.0, "warn")
        check.append(time.perf_counter() - t0)
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            ticket = run_fabrication(case["fold"], case["design"], case.get("points"), out,
                                     {"render": render}, crop=case.get("crop"))
            total.append(time.perf_counter() - t0)
            to_3mf.append(ticket["timings_s"]["to_3mf_s"])
            folded.append(ticket["timings_s"]["folded_solid_s"])
    return {"case": case["name"], "faces": ticket["embodiment"]["faces"],
            "triangles": sum(r["triangles"] for r in ticket["materials"]),
            "thumb_hole": ticket["thumb_hole"]["cut"], "first_to_3mf_s": to_3mf[0],
            "median_to_3mf_s": statistics.median(to_3mf), "median_total_s": statistics.median(total),
            "median_fold_check_s": statistics.median(check), "median_folded_solid_s": statistics.median(folded)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fold")
    parser.add_argument("--design")
    parser.add_argument("--points")
    parser.add_argument("--crop", help="JSON of the config's crop section")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--render", action="store_true", help="include the PNG render in 'total'")
    args = parser.parse_args(argv)
    logging.getLogger("orthosis").setLevel(logging.WARNING)
    with tempfile.TemporaryDirectory() as tmp:
        if args.fold:
            cases = [{"name": args.fold, "fold": args.fold, "design": args.design, "points": args.points,
                      "crop": json.loads(args.crop) if args.crop else None}]
        else:
            cases = [synthetic_inputs(Path(tmp))]
            for fold in sorted(REPO.glob("results/*/design/crease_pattern.fold")):
                design = fold.parent / "design.json"
                if design.is_file():
                    cases.append({"name": str(fold.relative_to(REPO)), "fold": fold, "design": design})
        rows = [bench(c, args.repeat, args.render) for c in cases]
    print(f"{'case':40s} {'faces':>5s} {'tris':>6s} {'thumb':>5s} {'1st->3MF':>9s} {'med->3MF':>9s} {'med total':>9s}  target")
    ok = True
    for r in rows:
        good = r["median_to_3mf_s"] <= TARGET_S
        ok &= good
        print(f"{r['case'][:40]:40s} {r['faces']:5d} {r['triangles']:6d} {str(r['thumb_hole']):>5s} "
              f"{r['first_to_3mf_s']:8.2f}s {r['median_to_3mf_s']:8.2f}s {r['median_total_s']:8.2f}s  "
              f"{'<=' if good else '>'} {TARGET_S:.0f} s {'ok' if good else 'MISSED'}")
    for r in rows:   # the checks inside "to 3MF": fold check (per-crease strains) and folded solid
        print(f"{r['case'][:40]:40s} fold check {1e3 * r['median_fold_check_s']:.1f} ms, folded-solid check "
              f"(panel collisions, arm intrusion) {r['median_folded_solid_s']:.2f} s (medians)")
    print(f"no baseline (no other implementation of this step to run here): checked against the {TARGET_S:.0f} s target only -> "
          f"{'met' if ok else 'MISSED'} (exit status {0 if ok else 1})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
