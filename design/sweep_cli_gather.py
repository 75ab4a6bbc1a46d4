"""`orthosis sweep-gather`: shards -> designs.csv, filter, automatic selection.

    orthosis sweep-gather --shards-csv results/{case}/sweep/shards/*.csv \
        --ellipses results/{case}/ellipses.json [--arm-cloud results/{case}/reconstruction/points.ply] \
        --options '<json as for sweep-shard>' --designs results/{case}/sweep/designs.csv \
        --selected results/{case}/sweep/selected.json [--report results/{case}/sweep/report.json] [--workers 2]

The shards carry every metric (surface metrics for the filtered designs when
they were given the cloud), so the gather only checks, scores and ranks; it
adds the crease width and margin under the options' hinge (the config's
fabrication keys, so changing them reruns only the gather) and checks the
best-scored candidates' realised folded form, fitted to the arm as the design
stage fits it (the options' fit keys, design.clearance_mm and
design.max_protrusion_mm; --arm-cloud, else --cloud, is the arm, else the
ellipse stack's surface), before naming the winner; --workers processes compute
those checks ahead (the same selection for any number).  The figures of the
sweep are `orthosis sweep-figures` (design.sweep_cli_figures), a job of their
own, so the design stage need not wait for them.  The shards' per-design run
times are summarised in --report and left out of designs.csv and selected.json,
which depend on the input alone.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--shards-csv", nargs="+", required=True, help="all shard CSVs of the sweep")
    parser.add_argument("--ellipses", required=True, help="ellipses.json the shards were computed from")
    parser.add_argument("--cloud", default=None, help="cropped arm cloud (PLY): the arm of the realised check when "
                        "--arm-cloud is not given")
    parser.add_argument("--arm-cloud", default=None, help="the cloud the realised check fits each candidate to, as "
                        "the design stage does (reconstruction/points.ply; default --cloud, else the ellipse stack)")
    parser.add_argument("--options", default="{}", help="the same JSON the shards were given")
    parser.add_argument("--designs", required=True, help="designs.csv to write (one row per design)")
    parser.add_argument("--selected", required=True, help="selected.json to write (winner, runners-up, why)")
    parser.add_argument("--workers", type=int, default=1, help="processes for the realised checks of the best-scored "
                        "candidates (computed ahead in rank order; the same selection for any number)")
    parser.add_argument("--report", default=None, help="report.json to write: run-time summary of the shards")


def realised_fit(ellipses, spec, opts, arm) -> dict:
    """The realised check of grid point ``spec``: the design stage's own fitted build
    (design.fit.fit_design) -> its largest valley and mountain fold angle (deg), its fit
    (protrusion_max_mm, mean_gap_mm, max_gap_mm, stack_offset_mm) and the build itself (solution:
    design.fit.solution_record, which selected.json carries for the winner, so the design stage
    builds it without optimising again); a few seconds."""
    from design.fit import fit_design, solution_record
    from design.sweep import design_options, fold_extremes

    fd = fit_design(ellipses.take(list(spec.subset_idx)), design_options(spec, opts), arm, opts.fit_options())
    p = fd.pattern
    out = fold_extremes(p.fold_angle_deg[p.assignment != "B"])
    out.update(protrusion_max_mm=fd.report.protrusion_max_mm, mean_gap_mm=fd.report.mean_gap_mm,
               max_gap_mm=fd.report.max_gap_mm, stack_offset_mm=float(fd.offset_mm), solution=solution_record(fd))
    return out


_REALISE = None      # the forked workers' realised check (set before the pool forks)
REALISE_TIMEOUT_S = 900.0     # one check takes seconds; a worker killed from outside never answers


def _realise_in_worker(k: int) -> dict:
    return _REALISE(k)


def _warm_worker() -> None:
    """A worker's start: load what a realised check needs (the compiled kernels, SciPy's solvers),
    about a second, while the gather still reads the shards.  Never raises (a pool whose
    initializer fails respawns its workers for ever); a check then loads them itself."""
    try:
        import scipy.optimize  # noqa: F401
        import scipy.sparse.linalg  # noqa: F401

        import design.realise  # noqa: F401
        import design.unfold  # noqa: F401
        from design.sweep_batch import warm_kernels

        warm_kernels()
    except Exception:  # noqa: BLE001 - a warm-up only
        pass


class AheadRealiser:
    """select()'s realise callback, computed ahead: once select plans the candidates (rank order),
    ``workers`` forked processes compute the next ones while the current one is awaited.  Each
    check is a pure function of its design, so the selection is the same for any number of workers;
    checks computed ahead and never asked for (after the winner) are dropped.  workers <= 1: in
    this process, one at a time."""

    def __init__(self, realise: Callable[[int], dict], workers: int):
        self.realise, self.workers = realise, max(1, int(workers))
        self.pool, self.order, self.pending = None, [], {}

    def start(self) -> None:
        """Fork the workers now (workers > 1): they load the solvers while this process goes on."""
        global _REALISE
        if self.workers > 1 and self.pool is None:
            import multiprocessing

            _REALISE = self.realise          # fork: the workers inherit the arm and the ellipses, nothing pickled
            self.pool = multiprocessing.get_context("fork").Pool(self.workers, initializer=_warm_worker)

    def plan(self, ids: list[int]) -> None:
        self.order = list(ids)
        if len(self.order) > 1:
            self.start()

    def __call__(self, k: int) -> dict:
        if self.pool is None:
            return self.realise(k)
        pos = self.order.index(k)
        for j in self.order[pos:pos + self.workers]:        # this one and the next workers - 1 in flight
            if j not in self.pending:
                self.pending[j] = self.pool.apply_async(_realise_in_worker, (j,))
        import multiprocessing

        try:
            return self.pending.pop(k).get(timeout=REALISE_TIMEOUT_S)
        except multiprocessing.TimeoutError:
            raise RuntimeError(f"sweep-gather: the realised check of design {k} gave no answer within "
                               f"{REALISE_TIMEOUT_S:g} s (a worker killed, e.g. out of memory?); rerun with "
                               "--workers 1") from None

    def close(self) -> None:
        if self.pool is not None:
            self.pool.terminate()                 # checks ahead of the winner are not needed
            self.pool.join()
            self.pool = None


def runtime_summary(runtime_s, gather_s: float) -> dict:
    """Run-time facts of a sweep (seconds of wall time per design, as the shards measured them)."""
    import numpy as np

    t = np.asarray(runtime_s, dtype=float)
    t = t[np.isfinite(t)]
    if len(t) == 0:
        return {"designs_timed": 0, "gather_s": gather_s}
    return {"designs_timed": int(len(t)), "per_design_s": {"median": float(np.median(t)),
            "p90": float(np.percentile(t, 90)), "max": float(t.max()), "mean": float(t.mean())},
            "sum_s": float(t.sum()), "gather_s": gather_s}


def run(args: argparse.Namespace) -> None:
    from design.ellipse_set import EllipseSet
    from design.select import select
    from design.fit import Arm
    from design.sweep import CellsAhead, gather_tables, write_table
    from design.sweep_cli import parse_options
    from design.sweep_grid import SweepGrid
    from pipeline.io import read_points_ply, write_json
    from pipeline.log import get_logger

    log = get_logger("sweep")
    opts = parse_options(args.options)
    ellipses = EllipseSet.from_json(args.ellipses)
    grid = SweepGrid(ellipses.heights_mm, opts)
    t0 = time.perf_counter()
    arm_ply = args.arm_cloud or args.cloud
    arm_cloud = read_points_ply(arm_ply)["points"] if arm_ply else None
    arm = Arm.from_stack(ellipses) if arm_cloud is None else Arm.from_cloud(arm_cloud, ellipses)
    # the best-scored candidates are checked on their realised folded form, fitted to the arm
    # (what the design stage writes); the workers start (and load their solvers) before the shards are read
    realiser = AheadRealiser(lambda k: realised_fit(ellipses, grid.design(k), opts, arm), args.workers)
    realiser.start()
    try:
        df = gather_tables(args.shards_csv, grid)
    except BaseException:
        realiser.close()
        raise
    # designs.csv's unchanged columns are formatted while the realised checks run (this process waits)
    ahead = CellsAhead(df.drop(columns="runtime_s"))

    def plan(ids: list[int]) -> None:
        realiser.plan(ids)
        ahead.start()

    def estimate(ids: list[int]) -> dict:
        from design.stiffness_estimate import estimate_designs

        t = time.perf_counter()
        est = estimate_designs(ellipses, [grid.design(k) for k in ids], opts)
        best = min(est.items(), key=lambda kv: (kv[1]["wrist_rotation_deg"], kv[0])) if est else None
        log.info("stiffness estimate (reduced model) of the %d best-scored printable designs in %.2f s%s", len(est),
                 time.perf_counter() - t, f"; stiffest: design {best[0]}, {best[1]['wrist_rotation_deg']:.1f} deg"
                 if best else "")
        return est

    try:
        selected, df = select(df, opts, grid.counts(), realise=realiser, plan=plan, estimate=estimate)
    finally:
        realiser.close()
    for c in selected.get("realised_check", {}).get("checked", []):
        log.info("realised form of design %d: largest valley %.1f deg, mountain %.1f deg -> creases up to %.2f mm "
                 "(margin %.2f at sweep.max_crease_width_mm); fitted: mean gap %.2f mm, largest gap %.1f mm, "
                 "protrusion %.3f mm: %s", c["design_id"], c["max_valley_fold_deg"],
                 c["max_mountain_fold_deg"], c["crease_width_needed_mm"], c["crease_margin"], c["mean_gap_mm"],
                 c["max_gap_mm"], c["protrusion_max_mm"],
                 "accepted" if c["ok"] else ("fit missed" if c["crease_ok"] else
                                             f"beyond sweep.max_crease_width_mm {opts.max_crease_width_mm:g}"))
    log.info("gathered %d designs from %d shards, %d pass the filter, selected in %.1f s", len(df),
             len(args.shards_csv), selected["counts"]["passed"], time.perf_counter() - t0)
    if selected.get("dropped_metrics"):
        log.warning("not scored (no values): %s", ", ".join(selected["dropped_metrics"]))
    selected["source"] = {"ellipses": str(args.ellipses), "shards": len(args.shards_csv), "options": opts.to_dict()}
    if args.report:
        write_json(args.report, runtime_summary(df["runtime_s"].to_numpy(dtype=float), time.perf_counter() - t0))
    write_table(df.drop(columns="runtime_s"), args.designs, ahead)
    write_json(args.selected, selected)
    w = selected["winner"]
    log.info("winner: %s", "none" if w is None else
             f"design {w['design_id']} zeta={w['zeta']} n={w['polygon_degree']} S={w['heights_mm']} "
             f"w={w['weights']} score={w['score']:.4f}")
