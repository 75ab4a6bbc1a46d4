"""Benchmark: our Eq. 10 solver against the paper's formulation in SciPy.

Instances: cut subsets S of the Table 1 design space (first and last ellipse,
consecutive cuts >= 30 mm apart, METHOD_NOTES §4), drawn with a fixed seed
for every ζ in {5, 6, 7, 8} and n in {5, 6, 7}, both weight vectors.

Baseline: the paper's exact problem (Eq. 10a objective sum_c (area_c - area(e_c))^2
in mm^4; Eq. 10c/10d as max(0, .) equality constraints, 10d in radians as
printed; the envelope as linear constraints on the gaps, METHOD_NOTES §2),
solved by ``scipy.optimize.minimize(method="trust-constr")`` with numerical
('2-point') gradients and BFGS Hessians, stopped after 300 ζ objective
evaluations (the paper's budget), from the same initial guess as ours.

"At least as good": with v = w1 * mean length violation (mm) + w2 * mean
developability violation (deg) (the metrics of METHOD_NOTES §2, weighted as in
Eq. 10c/10d), ours is at least as good when v_ours < v_base - EPS_V, or when
|v_ours - v_base| <= EPS_V and ours' Eq. 10a objective is at most the
baseline's times (1 + EPS_OBJ).

    .venv/bin/python bench/bench_design.py                 # default: 2 subsets per (ζ, n, w)
    .venv/bin/python bench/bench_design.py --per-cell 1 --ours-only
    .venv/bin/python bench/bench_design.py --ellipses results/synthetic_arm/ellipses.json
"""

from __future__ import annotations

import argparse
import json
import os

# One BLAS thread (what the sweep does): OpenBLAS workers left spinning after the
# baseline would otherwise be billed to the timing of ours.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from design.tolerances import GAP_MARGIN_RAD, GAP_MIN_RAD  # noqa: E402
from design import yoshimura as yo  # noqa: E402
from design.ellipse_set import EllipseSet, demo_forearm  # noqa: E402
from design.optimize import DesignOptions, evaluate_metrics, initial_guess, optimize_design  # noqa: E402

EPS_V = 0.01      # mm or deg (weighted): violations closer than this count as equal
EPS_OBJ = 1e-3    # relative: objectives closer than this count as equal
GROUND_TRUTH = Path(__file__).resolve().parents[1] / "data" / "synthetic_arm" / "ground_truth.json"


def table1_subsets(heights_mm: np.ndarray, zeta: int, min_gap_mm: float = 30.0) -> list[tuple[int, ...]]:
    """All index tuples of ζ heights with the first and last, consecutive gaps >= min_gap_mm."""
    h = np.asarray(heights_mm)
    last = len(h) - 1
    out: list[tuple[int, ...]] = []

    def extend(prefix: list[int]) -> None:
        if len(prefix) == zeta - 1:
            if h[last] - h[prefix[-1]] >= min_gap_mm - 1e-9:
                out.append(tuple(prefix + [last]))
            return
        for k in range(prefix[-1] + 1, last):
            if h[k] - h[prefix[-1]] >= min_gap_mm - 1e-9:
                extend(prefix + [k])

    extend([0])
    return out


def instances(E: EllipseSet, per_cell: int, seed: int = 0):
    """(ζ, n, w, idx) tuples: per_cell random subsets for every (ζ, n, w)."""
    rng = np.random.default_rng(seed)
    out = []
    for zeta in (5, 6, 7, 8):
        subsets = table1_subsets(E.heights_mm, zeta)
        for n in (5, 6, 7):
            for w in ((1.0, 1.0), (10.0, 1.0)):
                picks = rng.choice(len(subsets), size=min(per_cell, len(subsets)), replace=False)
                out += [(zeta, n, w, subsets[int(k)]) for k in sorted(picks)]
    return out


def baseline(rings: EllipseSet, opts: DesignOptions, phi0: np.ndarray):
    """The paper's formulation with trust-constr and numerical gradients -> (phi, wall s, CPU s, evaluations)."""
    from scipy.optimize import BFGS, LinearConstraint, NonlinearConstraint, minimize

    zeta, n = phi0.shape
    N = zeta * n
    w1, w2 = opts.weights
    tol_l, tol_f = opts.tol_length_mm, np.deg2rad(opts.tol_developability_deg)
    area_e = yo.ellipse_area(rings.a_mm, rings.b_mm)
    count = [0]

    def objective(x):
        count[0] += 1
        return float(np.sum((yo.polygon_area(x.reshape(zeta, n), rings.a_mm, rings.b_mm) - area_e) ** 2))

    def constraints(x):
        P = yo.polygon_vertices(x.reshape(zeta, n), rings)
        c = [w1 * np.maximum(0.0, tol_l - yo.side_lengths(P)).ravel()]
        if zeta > 2:
            c.append(w2 * np.maximum(0.0, np.abs(yo.developability_error(P)) - tol_f).ravel())
        return np.concatenate(c)

    # gaps phi_{c,i+1} - phi_{c,i} (+ 2 pi for the last) in [GAP_MIN, pi - GAP_MARGIN]
    A = np.zeros((N, N))
    for c in range(zeta):
        for i in range(n):
            A[c * n + i, c * n + i] = -1.0
            A[c * n + i, c * n + (i + 1) % n] += 1.0
    lb = np.full(N, GAP_MIN_RAD)
    ub = np.full(N, np.pi - GAP_MARGIN_RAD)
    lb[n - 1::n] -= 2 * np.pi
    ub[n - 1::n] -= 2 * np.pi
    budget = opts.max_evaluations_per_cut * zeta

    def stop(intermediate_result):
        if count[0] >= budget:
            raise StopIteration

    t0, c0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(objective, phi0.ravel(), method="trust-constr", jac="2-point", hess=BFGS(),
                       constraints=[NonlinearConstraint(constraints, 0.0, 0.0, jac="2-point", hess=BFGS()),
                                    LinearConstraint(A, lb, ub)],
                       callback=stop, options={"maxiter": 10 ** 6})
    return res.x.reshape(zeta, n), time.perf_counter() - t0, time.process_time() - c0, count[0]


def weighted_violation(m: dict, w) -> float:
    return w[0] * m["mean_length_violation_mm"] + w[1] * m["mean_developability_violation_deg"]


def at_least_as_good(ours: dict, base: dict, w) -> bool:
    vo, vb = weighted_violation(ours, w), weighted_violation(base, w)
    if vo < vb - EPS_V:
        return True
    if abs(vo - vb) <= EPS_V:
        return ours["objective_mm4"] <= base["objective_mm4"] * (1.0 + EPS_OBJ)
    return False


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ellipses", help="ellipses.json to use (default: the bundled ground truth, else demo_forearm)")
    ap.add_argument("--per-cell", type=int, default=2, help="subsets per (ζ, n, w) cell (default 2: 48 instances)")
    ap.add_argument("--repeats", type=int, default=3, help="timing repeats of ours per instance (median)")
    ap.add_argument("--ours-only", action="store_true", help="skip the (slow) baseline")
    ap.add_argument("--cache", help="JSON file to read/write baseline results (skips re-solving)")
    ap.add_argument("--json", help="write per-instance results here")
    args = ap.parse_args(argv)

    if args.ellipses:
        E, name = EllipseSet.from_json(args.ellipses), args.ellipses
    elif GROUND_TRUTH.is_file():
        E = EllipseSet.from_records(json.loads(GROUND_TRUTH.read_text())["ellipses"], source=str(GROUND_TRUTH))
        name = str(GROUND_TRUTH)
    else:
        E, name = demo_forearm(), "demo_forearm (bundled ground truth absent)"
    cache = {}
    if args.cache and Path(args.cache).is_file():
        cache = json.loads(Path(args.cache).read_text())
    insts = instances(E, args.per_cell)
    print(f"ellipses: {name}; {len(insts)} instances")
    rows = []
    for zeta, n, w, idx in insts:
        rings = E.take(np.array(idx))
        opts = DesignOptions(polygon_degree=n, weights=w, tol_length_mm=20.0, tol_developability_deg=1.0)
        times, cpus = [], []
        for _ in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            res = optimize_design(rings, opts)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        row = {"zeta": zeta, "n": n, "w": list(w), "heights_mm": [float(x) for x in rings.heights_mm],
               "ours_s": statistics.median(times), "ours_cpu_s": statistics.median(cpus), "ours": res.metrics}
        if not args.ours_only:
            key = f"{zeta}-{n}-{w[0]:g},{w[1]:g}-{','.join(map(str, idx))}"
            if key not in cache:
                phi, secs, cpu, nev = baseline(rings, opts, initial_guess(rings, n))
                m = evaluate_metrics(phi, rings, opts)
                cache[key] = {"base_s": secs, "base_cpu_s": cpu, "base_evaluations": nev, "base": m}
            row.update(cache[key])
            row["ok"] = at_least_as_good(res.metrics, row["base"], w)
        rows.append(row)
        line = (f"ζ={zeta} n={n} w={w[0]:g},{w[1]:g} S={[int(h) for h in rings.heights_mm]}: "
                f"ours {row['ours_s'] * 1e3:6.1f} ms  v_len {res.metrics['mean_length_violation_mm']:.3f} mm "
                f"v_dev {res.metrics['mean_developability_violation_deg']:.3f} deg obj {res.metrics['objective_mm4']:.3e}")
        if not args.ours_only:
            b = row["base"]
            line += (f" | base {row['base_s']:6.2f} s v_len {b['mean_length_violation_mm']:.3f} "
                     f"v_dev {b['mean_developability_violation_deg']:.3f} obj {b['objective_mm4']:.3e} "
                     f"{'ok' if row['ok'] else 'WORSE'}")
        print(line, flush=True)
        if args.cache and not args.ours_only:
            Path(args.cache).write_text(json.dumps(cache, indent=1))
    ours_med = statistics.median(r["ours_s"] for r in rows)
    ours_cpu = statistics.median(r["ours_cpu_s"] for r in rows)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\nmachine: {os.cpu_count()} cores, load average {load:.1f} (CPU time is the process's own, "
          "unaffected by other jobs sharing the cores; wall time is not)")
    print(f"ours: median {ours_med * 1e3:.1f} ms wall, {ours_cpu * 1e3:.1f} ms CPU; mean "
          f"{statistics.mean(r['ours_s'] for r in rows) * 1e3:.1f} ms wall, max {max(r['ours_s'] for r in rows) * 1e3:.1f} ms "
          "per optimisation")
    for key, label in (("mean_length_violation_mm", "mean length violation mm"),
                       ("mean_developability_violation_deg", "mean developability violation deg")):
        print(f"ours {label}: median {statistics.median(r['ours'][key] for r in rows):.4f}, "
              f"max {max(r['ours'][key] for r in rows):.4f}")
    passed = sum(r["ours"]["mean_length_violation_mm"] <= 0.5 and r["ours"]["mean_developability_violation_deg"] <= 1.0
                 for r in rows)
    print(f"ours within the paper's filter (0.5 mm, 1 deg): {passed}/{len(rows)}")
    if not args.ours_only:
        base_med = statistics.median(r["base_s"] for r in rows)
        base_cpu = [r["base_cpu_s"] for r in rows if "base_cpu_s" in r]
        ok = sum(r["ok"] for r in rows)
        bpassed = sum(r["base"]["mean_length_violation_mm"] <= 0.5 and r["base"]["mean_developability_violation_deg"] <= 1.0
                      for r in rows)
        print(f"baseline (trust-constr, numerical gradients, 300 ζ evaluations): median {base_med:.2f} s wall"
              + (f", {statistics.median(base_cpu):.2f} s CPU" if len(base_cpu) == len(rows) else ""))
        print(f"speed-up (median / median): {base_med / ours_med:.0f}x wall"
              + (f", {statistics.median(base_cpu) / ours_cpu:.0f}x CPU" if len(base_cpu) == len(rows) else ""))
        for key, label in (("mean_length_violation_mm", "mean length violation mm"),
                           ("mean_developability_violation_deg", "mean developability violation deg")):
            print(f"baseline {label}: median {statistics.median(r['base'][key] for r in rows):.4f}, "
                  f"max {max(r['base'][key] for r in rows):.4f}")
        print(f"baseline within the paper's filter: {bpassed}/{len(rows)}")
        print(f"ours at least as good as the baseline: {ok}/{len(rows)} ({100.0 * ok / len(rows):.1f} %)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
