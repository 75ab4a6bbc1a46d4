"""The stage graph, stated once: every stage's inputs, outputs and ``orthosis`` command line.

The Snakemake rules (workflow/rules/*.smk) and the studio's exact build (studio/exact.py) both
read it, so a stage run by the workflow and one run by the studio are the same command on the
same files.  Paths are templates relative to the working directory with ``{case}`` (and, for a
sweep shard, ``{shard}``) left in: :func:`paths` fills them.  A stage's inputs and outputs may
depend on the case's config (the landmarks are an input only where a crop or range key is
``auto``; the STLs are named after the materials), so both are functions of the validated config.

It sits above the phases (the sweep's options need the hinge model's and the fit's keys) and
below the studio and the workflow, which use it.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.errors import InputError

AUTO = "auto"
RESULTS = "results/{case}"
LOGS = "logs/{case}"


@dataclass(frozen=True)
class Output:
    """One output of a stage: a path template; ``directory`` for a folder; ``caption`` (relative to
    workflow/rules/) and ``category`` when it goes into Snakemake's report."""

    path: str
    directory: bool = False
    caption: str | None = None
    category: str | None = None


@dataclass(frozen=True)
class Stage:
    """A stage: its rule name, the ``orthosis`` subcommand words, and three functions of the
    validated config: inputs (name -> template or list of templates), outputs (name -> Output) and
    args (config, inputs, outputs, wildcards -> the arguments after the subcommand; inputs and
    outputs as filled paths).  ``log`` is the log file's template."""

    name: str
    command: tuple[str, ...]
    inputs: Callable[[dict], dict[str, Any]]
    outputs: Callable[[dict], dict[str, Output]]
    args: Callable[[dict, Mapping, Mapping, Mapping], list[str]]
    log: str = ""
    optional_outputs: tuple[str, ...] = field(default=())   # outputs the studio may leave out (figures)


def compact_json(node: Any) -> str:
    """Canonical compact JSON of a config section: a change to any key reruns the stage."""
    return json.dumps(node, sort_keys=True, separators=(",", ":"))


def crop_is_auto(crop: Any) -> bool:
    """Whether the crop's base or planes come from the landmarks."""
    return crop == AUTO or any(crop.get(k, AUTO) == AUTO for k in ("base_mm", "planes"))


def range_is_auto(ellipses: Mapping) -> bool:
    """Whether the ellipse range comes from the landmarks."""
    return any(ellipses.get(k, AUTO) == AUTO for k in ("from_mm", "to_mm"))


def needs_landmarks(config: Mapping) -> bool:
    return crop_is_auto(config["crop"]) or range_is_auto(config["ellipses"])


def scale_source_json(config: Mapping) -> str:
    """What scales the cloud, for the ellipse stage's size check: the board (photos) or
    input.scan_units (a scan)."""
    inp = config["input"]
    if inp.get("scan"):
        source = {"kind": "scan", "scan_units": inp.get("scan_units", "mm")}
    else:
        source = {"kind": "board", "board": config["board"]}
    return compact_json(source)


def reconstruction_source(config: Mapping) -> str:
    """The photos folder or the scan file the reconstruction reads."""
    inp = config["input"]
    return inp["scan"] if inp.get("scan") else inp["photos"]


def source_digest(config: Mapping) -> str:
    """SHA-256 of the reconstruction's input by content: every file of the photos folder (name,
    size, bytes; sorted by name) or the scan file.  A rule param, so a photo replaced in place,
    under its old name and even its old mtime, still reruns the reconstruction; "" when the source
    is missing (the stage then says what is wrong)."""
    path = Path(reconstruction_source(config))
    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else ([path] if path.is_file() else [])
    h = hashlib.sha256()
    for f in files:
        h.update(f"{f.name}\0{f.stat().st_size}\0".encode())
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest() if files else ""


def sweep_options_json(config: Mapping) -> str:
    """The shards' options: the sweep section, the design tolerances and optimiser keys, so the
    sweep optimises exactly as the design stage does."""
    design = config["design"]
    return compact_json({**config["sweep"], "tol_length_mm": design["tol_length_mm"],
                         "tol_developability_deg": design["tol_developability_deg"],
                         "design": {k: design[k] for k in ("max_evaluations_per_cut", "starts")}})


def sweep_gather_options_json(config: Mapping) -> str:
    """The gather's options: the shards' plus the fabrication keys the hinge model reads, the
    design's fit keys and the stiffness keys of the reduced estimate (a change to them re-selects
    without rerunning the shards)."""
    from design.sweep_grid import fit_options, hinge_options, stiffness_options

    return compact_json({**json.loads(sweep_options_json(config)), "fabrication": hinge_options(config["fabrication"]),
                         "fit": fit_options(config["design"]),
                         "stiffness": stiffness_options(config.get("stiffness"))})


def sweep_shards(config: Mapping) -> int:
    return int(config["sweep"]["shards"])


def material_names(config: Mapping) -> tuple[str, str]:
    """(rigid, compliant) material names: the STLs are named after them."""
    m = config["fabrication"]["materials"]
    return m["rigid"]["name"], m["compliant"]["name"]


def _landmarks_arg(inputs: Mapping) -> list[str]:
    return ["--landmarks", str(inputs["landmarks"])] if "landmarks" in inputs else []


def _report(path: str, caption: str, category: str) -> Output:
    return Output(path, caption=f"../report/{caption}", category=category)


# -- the stages -------------------------------------------------------------------------------------
R = RESULTS


def _reconstruct_args(c, i, o, w):
    return ["--input", compact_json(c["input"]), "--board", compact_json(c.get("board")),
            "--options", compact_json(c["reconstruction"]), "--out", os.path.dirname(str(o["points"]))]


def _landmarks_args(c, i, o, w):
    ell = {k: c["ellipses"][k] for k in ("from_mm", "to_mm", "step_mm", "band_mm")}
    return (["--points", str(i["points"]), "--out", str(o["landmarks"]), "--crop", compact_json(c["crop"]),
             "--ellipses", compact_json(ell)] + (["--figure", str(o["figure"])] if "figure" in o else []))


def _crop_inputs(c):
    return {"points": f"{R}/reconstruction/points.ply", **({"landmarks": f"{R}/landmarks.json"} if crop_is_auto(c["crop"])
                                                          else {})}


def _crop_args(c, i, o, w):
    return (["--points", str(i["points"]), "--out", str(o["cropped"]), "--thumb", str(o["thumb"]),
             "--record", str(o["record"]), "--crop", compact_json(c["crop"])]
            + (["--figure", str(o["figure"])] if "figure" in o else []) + _landmarks_arg(i))


def _ellipses_inputs(c):
    return {"cloud": f"{R}/cropped.ply", **({"landmarks": f"{R}/landmarks.json"} if range_is_auto(c["ellipses"]) else {})}


def _ellipses_args(c, i, o, w):
    return (["--cloud", str(i["cloud"]), "--out", str(o["ellipses"])]
            + (["--figures-dir", os.path.dirname(str(o["figure"]))] if "figure" in o else [])
            + ["--options", compact_json(c["ellipses"]), "--scale-source", scale_source_json(c)] + _landmarks_arg(i))


def _design_inputs(c):
    return {"ellipses": f"{R}/ellipses.json", "cloud": f"{R}/reconstruction/points.ply",
            **({"selected": f"{R}/sweep/selected.json"} if c["design"]["select"] == "auto" else {})}


def _design_args(c, i, o, w):
    return (["--ellipses", str(i["ellipses"]), "--out-dir", os.path.dirname(str(o["design"])), "--cloud", str(i["cloud"]),
             "--options", json.dumps(c["design"], sort_keys=True)]
            + (["--selected", str(i["selected"])] if "selected" in i else []))


def _shard_args(c, i, o, w):
    return ["--ellipses", str(i["ellipses"]), "--cloud", str(i["cloud"]), "--shard", str(w["shard"]),
            "--shards", str(sweep_shards(c)), "--options", sweep_options_json(c), "--out", str(o["csv"])]


def _gather_inputs(c):
    return {"shards": [f"{R}/sweep/shards/{k}.csv" for k in range(sweep_shards(c))], "ellipses": f"{R}/ellipses.json",
            "cloud": f"{R}/cropped.ply", "arm": c.get("_sweep_arm_cloud", f"{R}/reconstruction/points.ply")}


def _gather_args(c, i, o, w):
    shards = i["shards"]
    shards = [shards] if isinstance(shards, str) else list(shards)
    return (["--shards-csv", *map(str, shards), "--ellipses", str(i["ellipses"]), "--cloud", str(i["cloud"]),
             "--arm-cloud", str(i["arm"]), "--options", sweep_gather_options_json(c), "--designs", str(o["designs"]),
             "--selected", str(o["selected"]), "--report", str(o["run_report"])])


def _sweep_figures_args(c, i, o, w):
    return ["--designs", str(i["designs"]), "--selected", str(i["selected"]), "--ellipses", str(i["ellipses"]),
            "--cloud", str(i["cloud"]), "--options", sweep_gather_options_json(c),
            "--fig-violations", str(o["violations"]), "--fig-counts", str(o["counts"]), "--fig-top", str(o["top"])]


def fabrication_options_json(config: Mapping) -> str:
    # render.png and folded_on_arm.png are declared outputs, so they are always drawn
    return json.dumps({**config["fabrication"], "render": True}, sort_keys=True)


def _fab_outputs(c):
    rigid, compliant = material_names(c)
    d = f"{R}/fabrication"
    return {"threemf": Output(f"{d}/orthosis.3mf"), "ticket": Output(f"{d}/ticket.json"),
            "ticket_md": Output(f"{d}/ticket.md"), "stl_rigid": Output(f"{d}/panels_{rigid}.stl"),
            "stl_compliant": Output(f"{d}/creases_{compliant}.stl"),
            "render": _report(f"{d}/render.png", "fabrication_render.rst", "Fabrication"),
            "folded": _report(f"{d}/folded_on_arm.png", "fabrication_folded.rst", "Fabrication")}


def _fab_args(c, i, o, w):
    return ["--fold", str(i["fold"]), "--design", str(i["design"]), "--cloud", str(i["cloud"]), "--thumb", str(i["thumb"]),
            "--crop", str(i["crop"]), "--ellipses", str(i["ellipses"]), "--out-dir", os.path.dirname(str(o["threemf"])),
            "--options", fabrication_options_json(c), "--stiffness", str(i["stiffness"])]


def stiffness_fabrication_json(config: Mapping) -> str:
    """The fabrication keys the stiffness model reads: what shapes the print (not the printer,
    the label or the renders), so that a tray change does not rerun the FE."""
    keep = {k: v for k, v in config["fabrication"].items() if k not in ("printer", "patient_label", "render")}
    return json.dumps(keep, sort_keys=True)


def _stiffness_args(c, i, o, w):
    return (["--fold", str(i["fold"]), "--design", str(i["design"]), "--cloud", str(i["cloud"]), "--thumb", str(i["thumb"]),
            "--crop", str(i["crop"]), "--ellipses", str(i["ellipses"]), "--out", str(o["stiffness"]),
            "--fabrication", stiffness_fabrication_json(c), "--options", json.dumps(c["stiffness"], sort_keys=True)]
            + (["--figure", str(o["figure"])] if "figure" in o else []))


F = f"{R}/figures"

STAGES: dict[str, Stage] = {s.name: s for s in (
    Stage("reconstruct", ("reconstruct",),
          lambda c: {"source": reconstruction_source(c)},
          lambda c: {"points": Output(f"{R}/reconstruction/points.ply"), "report": Output(f"{R}/reconstruction/report.json"),
                     "sparse": Output(f"{R}/reconstruction/sparse", directory=True)},
          _reconstruct_args, f"{LOGS}/reconstruct.log"),
    Stage("landmarks", ("landmarks",),
          lambda c: {"points": f"{R}/reconstruction/points.ply"},
          lambda c: {"landmarks": Output(f"{R}/landmarks.json"),
                     "figure": _report(f"{F}/landmarks.png", "reconstruction_landmarks.rst", "Reconstruction")},
          _landmarks_args, f"{LOGS}/landmarks.log", ("figure",)),
    Stage("crop", ("crop",), _crop_inputs,
          lambda c: {"cropped": Output(f"{R}/cropped.ply"), "thumb": Output(f"{R}/thumb.ply"),
                     "record": Output(f"{R}/crop.json"),
                     "figure": _report(f"{F}/crop.png", "reconstruction_crop.rst", "Reconstruction")},
          _crop_args, f"{LOGS}/crop.log", ("figure",)),
    Stage("ellipses", ("ellipses",), _ellipses_inputs,
          lambda c: {"ellipses": Output(f"{R}/ellipses.json"),
                     "figure": _report(f"{F}/ellipses_cuts.png", "ellipses_cuts.rst", "Ellipses"),
                     "stack": _report(f"{F}/ellipses_stack.png", "ellipses_stack.rst", "Ellipses")},
          _ellipses_args, f"{LOGS}/ellipses.log", ("figure", "stack")),
    Stage("design", ("design",), _design_inputs,
          lambda c: {"design": Output(f"{R}/design/design.json"), "folded": Output(f"{R}/design/folded.ply"),
                     "svg": Output(f"{R}/design/crease_pattern.svg"), "fold": Output(f"{R}/design/crease_pattern.fold"),
                     "figure": _report(f"{R}/design/design.png", "design_pattern.rst", "Design")},
          _design_args, f"{LOGS}/design.log"),
    Stage("sweep_shard", ("sweep-shard",),
          lambda c: {"ellipses": f"{R}/ellipses.json", "cloud": f"{R}/cropped.ply"},
          lambda c: {"csv": Output(f"{R}/sweep/shards/{{shard}}.csv")},
          _shard_args, f"{LOGS}/sweep_shard_{{shard}}.log"),
    Stage("sweep_gather", ("sweep-gather",), _gather_inputs,
          lambda c: {"designs": Output(f"{R}/sweep/designs.csv"), "selected": Output(f"{R}/sweep/selected.json"),
                     "run_report": Output(f"{R}/sweep/report.json")},
          _gather_args, f"{LOGS}/sweep_gather.log"),
    Stage("sweep_figures", ("sweep-figures",),
          lambda c: {"designs": f"{R}/sweep/designs.csv", "selected": f"{R}/sweep/selected.json",
                     "ellipses": f"{R}/ellipses.json", "cloud": f"{R}/cropped.ply"},
          lambda c: {"violations": _report(f"{R}/sweep/violations.png", "sweep_violations.rst", "Design space"),
                     "counts": _report(f"{R}/sweep/filter_counts.png", "sweep_counts.rst", "Design space"),
                     "top": _report(f"{R}/sweep/top_designs.png", "sweep_top.rst", "Design space")},
          _sweep_figures_args, f"{LOGS}/sweep_figures.log"),
    Stage("stiffness", ("stiffness",),
          lambda c: {"fold": f"{R}/design/crease_pattern.fold", "design": f"{R}/design/design.json",
                     "cloud": f"{R}/cropped.ply", "thumb": f"{R}/thumb.ply", "crop": f"{R}/crop.json",
                     "ellipses": f"{R}/ellipses.json"},
          lambda c: {"stiffness": Output(f"{R}/fabrication/stiffness.json"),
                     "figure": _report(f"{F}/stiffness.png", "stiffness_deformed.rst", "Fabrication")},
          _stiffness_args, f"{LOGS}/stiffness.log"),
    Stage("fabricate", ("fabricate",),
          lambda c: {"fold": f"{R}/design/crease_pattern.fold", "design": f"{R}/design/design.json",
                     "cloud": f"{R}/cropped.ply", "thumb": f"{R}/thumb.ply", "crop": f"{R}/crop.json",
                     "ellipses": f"{R}/ellipses.json", "stiffness": f"{R}/fabrication/stiffness.json"},
          _fab_outputs, _fab_args, f"{LOGS}/fabrication.log"),
    Stage("report_reconstruction", ("figure", "reconstruction"),
          lambda c: {"report": f"{R}/reconstruction/report.json", "points": f"{R}/reconstruction/points.ply"},
          lambda c: {"cloud": _report(f"{F}/reconstruction_cloud.png", "report_reconstruction_cloud.rst", "Reconstruction"),
                     "metrics": _report(f"{F}/reconstruction_metrics.html", "report_reconstruction_metrics.rst",
                                        "Reconstruction")},
          lambda c, i, o, w: ["--report", str(i["report"]), "--points", str(i["points"]), "--cloud-png", str(o["cloud"]),
                              "--metrics-html", str(o["metrics"])],
          f"{LOGS}/report_reconstruction.log"),
    Stage("report_ellipses", ("figure", "ellipses"),
          lambda c: {"ellipses": f"{R}/ellipses.json"},
          lambda c: {"residuals": _report(f"{F}/ellipses_residuals.png", "report_ellipses_residuals.rst", "Ellipses"),
                     "metrics": _report(f"{F}/ellipses_metrics.html", "report_ellipses_metrics.rst", "Ellipses"),
                     # the scale and the arm's circumferences, on the report's first page (report/workflow.rst)
                     "size_check": Output(f"{F}/size_check.rst")},
          lambda c, i, o, w: ["--ellipses", str(i["ellipses"]), "--residuals-png", str(o["residuals"]),
                              "--metrics-html", str(o["metrics"]), "--size-check-rst", str(o["size_check"])],
          f"{LOGS}/report_ellipses.log"),
    Stage("report_design", ("figure", "design"),
          lambda c: {"design": f"{R}/design/design.json", "folded": f"{R}/design/folded.ply",
                     "fold": f"{R}/design/crease_pattern.fold", "cloud": f"{R}/cropped.ply",
                     "ellipses": f"{R}/ellipses.json", "points": f"{R}/reconstruction/points.ply"},
          lambda c: {"fit_map": _report(f"{F}/design_fit_map.png", "report_design_fit_map.rst", "Design"),
                     "on_arm": _report(f"{F}/design_on_arm.png", "report_design_on_arm.rst", "Design"),
                     "crease": _report(f"{F}/design_crease_pattern.png", "report_design_crease_pattern.rst", "Design"),
                     "metrics": _report(f"{F}/design_metrics.html", "report_design_metrics.rst", "Design")},
          lambda c, i, o, w: ["--design", str(i["design"]), "--folded", str(i["folded"]), "--fold", str(i["fold"]),
                              "--cloud", str(i["cloud"]), "--on-arm-png", str(o["on_arm"]), "--crease-png", str(o["crease"]),
                              "--metrics-html", str(o["metrics"]), "--ellipses", str(i["ellipses"]),
                              "--fit-cloud", str(i["points"]), "--fit-png", str(o["fit_map"])],
          f"{LOGS}/report_design.log"),
    Stage("report_sweep", ("figure", "sweep"),
          lambda c: {"selected": f"{R}/sweep/selected.json"},
          lambda c: {"table": _report(f"{F}/sweep_top_designs.html", "report_sweep_table.rst", "Design space")},
          lambda c, i, o, w: ["--selected", str(i["selected"]), "--table-html", str(o["table"]), "--top", "10"],
          f"{LOGS}/report_sweep.log"),
    Stage("report_fabrication", ("figure", "fabrication"),
          lambda c: {"ticket": f"{R}/fabrication/ticket.json", "ticket_md": f"{R}/fabrication/ticket.md"},
          lambda c: {"ticket": _report(f"{F}/fabrication_ticket.html", "report_fabrication_ticket.rst", "Fabrication")},
          lambda c, i, o, w: ["--ticket", str(i["ticket"]), "--ticket-md", str(i["ticket_md"]),
                              "--ticket-html", str(o["ticket"])],
          f"{LOGS}/report_fabrication.log"),
)}


def stages_for(config: Mapping) -> list[str]:
    """The stages a case runs (the landmarks only where a crop or range key is auto)."""
    return [s for s in STAGES if s != "landmarks" or needs_landmarks(config)]


def fill(template: str, case: str, **wildcards: Any) -> str:
    return template.replace("{case}", case).format(**{k: v for k, v in wildcards.items()}) if wildcards else \
        template.replace("{case}", case)


def paths(templates: Mapping[str, Any], case: str, **wildcards: Any) -> dict[str, Any]:
    """name -> filled path (lists filled element by element; Outputs by their path)."""
    out = {}
    for name, t in templates.items():
        t = t.path if isinstance(t, Output) else t
        out[name] = [fill(x, case, **wildcards) for x in t] if isinstance(t, list) else fill(t, case, **wildcards)
    return out


def command(stage: str, config: Mapping, inputs: Mapping, outputs: Mapping, wildcards: Mapping | None = None) -> list[str]:
    """The subcommand words and arguments of ``stage`` on filled inputs and outputs (no --log)."""
    s = STAGES[stage]
    return [*s.command, *s.args(config, inputs, outputs, dict(wildcards or {}))]


def shell_args(stage: str, config: Mapping, inputs: Mapping, outputs: Mapping, wildcards: Mapping | None = None) -> str:
    """:func:`command` as one shell-quoted string (what a rule's shell: runs after ``orthosis --log {log}``)."""
    return " ".join(shlex.quote(a) for a in command(stage, config, inputs, outputs, wildcards))


def targets(config: Mapping, case: str) -> list[str]:
    """Every output of every stage a case runs (rule all), shard files excluded (the gather asks for them)."""
    out: list[str] = []
    for name in stages_for(config):
        if name == "sweep_shard":
            continue
        out.extend(paths(STAGES[name].outputs(config), case).values())
    return out


# Folders a stage owns whole (it replaces them, refusing one that holds anything else): with the
# names it writes there.  reconstruction.reconstruct.RECONSTRUCTION_ENTRIES, checked by a test.
OWNED_FOLDERS: dict[str, tuple[str, ...]] = {
    f"{R}/reconstruction": ("points.ply", "report.json", "sparse", "images"),
}


def check_output_folders(config: Mapping, case: str) -> None:
    """Refuse, before Snakemake deletes anything, output locations no stage may write: a folder on the
    way to an output that is a symbolic link leading out of results/ (Snakemake would delete the old
    outputs through it), an output that is a link, and an owned folder holding files its stage
    does not write.  InputError naming the path."""
    from pipeline.outdirs import check_owned_dir

    results = Path("results").resolve()
    for template, entries in OWNED_FOLDERS.items():
        check_owned_dir(fill(template, case), entries)
    for name in stages_for(config):
        for path in paths(STAGES[name].outputs(config), case, shard=0).values():
            p = Path(path)
            if p.is_symlink():
                raise InputError(f"{p}: an output is a symbolic link; expected a real file the stage replaces "
                                 "(remove the link)")
            for parent in [*reversed(p.parents)]:
                if parent == Path(".") or not parent.is_symlink():
                    continue
                real = parent.resolve()
                if real != results and results not in real.parents:
                    raise InputError(f"{parent}: a symbolic link to {real}, outside results/; expected the case's "
                                     "outputs below results/ (a rerun would delete files there)")
