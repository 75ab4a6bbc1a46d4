"""Benchmark: the crease cross-section FE of a finished case's print (fabrication.crease_fe), one
chained CalculiX run per fold sense and width against one run per class, side by side in this
process.

What it measures, on a finished case (default results/synthetic_arm, after `make run`): the
print's creases grouped into classes as the fabrication stage groups them; the chained check
(mechanics.fe.crease_section.check_creases: one run per (sense, width, top width), read at
every 5°) and the baseline (crease_section_fe once per class); their wall times and ratio, that
the two give the same strains, and the calibration the check reports (FE over arc model).

    .venv/bin/python bench/bench_crease_fe.py
    .venv/bin/python bench/bench_crease_fe.py --case results/other_case --max-deg 40
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default=str(ROOT / "results" / "synthetic_arm"), help="a finished case's results folder")
    ap.add_argument("--config", default=str(ROOT / "configs" / "config.yaml"))
    ap.add_argument("--max-deg", type=float, default=None, help="only creases folded at most this far (a shorter run)")
    args = ap.parse_args()

    import yaml

    from design.fold_file import read_fold
    from fabrication.fold_check import crease_widths
    from fabrication.stage import FabricationOptions
    from mechanics.fe import ccx
    from mechanics.fe.crease_section import check_creases, crease_classes, crease_section_fe
    from pipeline.config import section_defaults

    case = Path(args.case)
    fold = case / "design" / "crease_pattern.fold"
    if not fold.is_file():
        sys.exit(f"error: {case}: not a finished case (no design/crease_pattern.fold); run `make run` first")
    cfg = yaml.safe_load(Path(args.config).read_text()) or {}
    opts = FabricationOptions.from_dict({**section_defaults("fabrication"), **(cfg.get("fabrication") or {})})
    spec = opts.hinge_spec()
    if spec.compliant_layer_mm is None:
        sys.exit(f"error: {args.config}: fabrication.hinge {spec.kind} has no membrane; the section FE is the membrane's")
    pattern = read_fold(fold)
    widths, tops = crease_widths(pattern, spec)
    idx = np.flatnonzero(pattern.assignment != "B")
    psi, w, top = pattern.fold_angle_deg[idx], widths[idx], tops[idx]
    if args.max_deg is not None:
        keep = np.abs(psi) <= args.max_deg
        psi, w, top = psi[keep], w[keep], top[keep]
    classes = crease_classes(psi, w, top)["classes"]
    t, h = spec.thickness_mm, spec.compliant_layer_mm
    print(f"case {case.name}: {len(psi)} creases in {len(classes)} classes, CalculiX {ccx.version()}")
    t0 = time.perf_counter()
    chained = check_creases(psi, w, top, t, h, allowable_tension=spec.allowable_tensile_strain,
                            allowable_compression=spec.allowable_compressive_strain, threads=2)
    t_chained = time.perf_counter() - t0
    t0 = time.perf_counter()
    singles = [crease_section_fe(c["psi_deg"], c["width_mm"], c["top_width_mm"], t, h, threads=1) if c["psi_deg"] else None
               for c in classes]
    t_single = time.perf_counter() - t0
    worst_diff = max(abs(c["checked_tension"] - s["checked_tension"]) + abs(c["checked_compression"] - s["checked_compression"])
                     for c, s in zip(chained["classes"], singles) if s is not None)
    print(f"chained  : {chained['fe_runs']} CalculiX runs, {t_chained:.1f} s (two at a time)")
    print(f"per class: {sum(s is not None for s in singles)} CalculiX runs, {t_single:.1f} s (one at a time)")
    print(f"ratio per class / chained wall time = {t_single / t_chained:.2f}; largest strain difference {worst_diff:.2e}")
    cal = [c["fe_over_arc"] for c in chained["classes"] if np.isfinite(c["fe_over_arc"])]
    print(f"averaged FE strain over the arc model's h|psi|/w: {min(cal):.3f} .. {max(cal):.3f}; smallest margin "
          f"{np.nanmin(chained['margin']):.3f}: {'ok' if chained['ok'] else 'FAILS'}")


if __name__ == "__main__":
    main()
