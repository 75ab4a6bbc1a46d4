"""Benchmark: the stiffness stage's FE model of the default case, at the default mesh against a
finer one, side by side in this process.

What it measures, on a finished case (default results/synthetic_arm, after `make run`):

* the default model (config `stiffness.mesh`, 2 mm in the creases, 16 mm in the panels): the
  stiffness per load case (flexion, radial deviation, pronation; the others are their mirror
  images in the linear model), the model's size, the time to build it (mesh, fold, deck) and the
  CalculiX time;
* the reference: the same model meshed finer (``--crease-mm``, ``--panel-mm``; default 1.0 and
  8 mm), the same figures;
* the ratios: default stiffness over the reference's (the mesh error; docs/stiffness.md asks
  for less than 5 %) and the reference's FE time over the default's.

The vents are left out of both (the stage cuts them; they change the stiffness by about 0.1 %),
so that the two models differ only in their mesh.  Both run their load cases two at a time, one
CalculiX process each, as the stage does.

    .venv/bin/python bench/bench_stiffness.py
    .venv/bin/python bench/bench_stiffness.py --case results/other_case --crease-mm 1.2 --panel-mm 8
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CASES = ("flexion", "radial", "pronation")


def model_run(prep, st: dict, frame, rigid, compliant, moments: dict) -> dict:
    from fabrication.stiffness.build import build
    from fabrication.stiffness.model import assemble, solve_cases

    t0 = time.perf_counter()
    built = build(prep, st, frame.long, bool(st["fold_stops"]))
    asm = assemble(built.model, rigid, compliant, built.held, built.hand, built.ties, built.stops)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    probe = float(st["hand_weight_moment_nm"]) if asm.unilateral else None
    raw = solve_cases(asm, frame, moments, probe, int(st["threads"]), float(st["timeout_s"]), cases=CASES)
    t_fe = time.perf_counter() - t0
    k = {c: moments[c] / raw[c]["rotation_rad"][-1] for c in CASES}
    return {"nodes": len(built.model.xyz), "elements": len(built.model.wedges), "build_s": t_build, "fe_s": t_fe,
            "stiffness_nm_per_rad": k}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default=str(ROOT / "results" / "synthetic_arm"), help="a finished case's results folder")
    ap.add_argument("--config", default=str(ROOT / "configs" / "config.yaml"))
    ap.add_argument("--crease-mm", type=float, default=1.0, help="the reference mesh's crease element size")
    ap.add_argument("--panel-mm", type=float, default=8.0, help="the reference mesh's panel element size")
    args = ap.parse_args()

    import yaml

    from design.fold_file import read_fold
    from fabrication.cli import arm_cloud, read_crop_record
    from fabrication.stage import FabricationOptions, prepare_print, read_points
    from fabrication.stiffness.model import load_frame
    from mechanics.fe import ccx
    from mechanics.fe.materials import AGILUS_POISSON, VERO_POISSON, Elastic, shore_a_to_young_mpa
    from pipeline.config import section_defaults
    from pipeline.io import read_json

    case = Path(args.case)
    if not (case / "fabrication" / "stiffness.json").is_file():
        sys.exit(f"error: {case}: not a finished case (no fabrication/stiffness.json); run `make run` first")
    cfg = yaml.safe_load(Path(args.config).read_text()) or {}
    fab = {**section_defaults("fabrication"), **(cfg.get("fabrication") or {})}
    st = {**section_defaults("stiffness"), **(cfg.get("stiffness") or {})}
    opts = FabricationOptions.from_dict(fab)
    pattern = read_fold(case / "design" / "crease_pattern.fold")
    prep = prepare_print(pattern, arm_cloud(str(case / "cropped.ply"), str(case / "thumb.ply")),
                         read_crop_record(str(case / "crop.json")), opts)
    thumb = read_points(str(case / "thumb.ply"), allow_empty=True)
    frame = load_frame(read_json(case / "ellipses.json")["ellipses"],
                       None if len(thumb) == 0 else np.median(thumb, axis=0), st["hand"])
    rigid = Elastic("VERO", float(st["rigid_young_mpa"]), VERO_POISSON, "config")
    compliant = Elastic("AGILUS", shore_a_to_young_mpa(float(st["compliant_shore_a"])), AGILUS_POISSON, "config")
    tgt = st["target"]
    moments = {"flexion": float(tgt["bending_moment_nm"]), "radial": float(tgt["bending_moment_nm"]),
               "pronation": float(tgt["torsion_moment_nm"])}
    print(f"case {case.name}: {pattern.n_faces} faces, CalculiX {ccx.version()}, {st['threads']} load cases at a time")
    default = model_run(prep, st, frame, rigid, compliant, moments)
    fine_st = json.loads(json.dumps(st))
    fine_st["mesh"] = {"crease_mm": args.crease_mm, "panel_mm": args.panel_mm}
    fine = model_run(prep, fine_st, frame, rigid, compliant, moments)
    rows = (("default", st["mesh"], default), ("reference", fine_st["mesh"], fine))
    for name, mesh, r in rows:
        k = r["stiffness_nm_per_rad"]
        ks = ", ".join(f"{c} {k[c]:.3f} N·m/rad ({math.radians(1) * k[c]:.4f} N·m/°)" for c in CASES)
        print(f"{name:9s} mesh {mesh['crease_mm']:g}/{mesh['panel_mm']:g} mm: {r['nodes']} nodes, {r['elements']} wedges; "
              f"build {r['build_s']:.1f} s, CalculiX {r['fe_s']:.1f} s; {ks}")
    for c in CASES:
        print(f"ratio {c}: default / reference stiffness = "
              f"{default['stiffness_nm_per_rad'][c] / fine['stiffness_nm_per_rad'][c]:.4f}")
    print(f"ratio FE time: reference / default = {fine['fe_s'] / default['fe_s']:.2f}")
    worst = max(abs(default["stiffness_nm_per_rad"][c] / fine["stiffness_nm_per_rad"][c] - 1.0) for c in CASES)
    print(f"largest mesh change {100 * worst:.2f} % (target < 5 %): {'ok' if worst < 0.05 else 'OVER'}")


if __name__ == "__main__":
    main()
