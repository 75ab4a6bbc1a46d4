# Shared helpers for all rule files.  CASE and config come from the Snakefile.  Shell commands call the `orthosis` console script of the
# interpreter that runs Snakemake, so a venv works without activating it.
import os
import sys

shell.prefix(f'export PATH="{os.path.dirname(sys.executable)}:$PATH"; ')


def section_json(*keys):
    """Canonical JSON of a config section, for params: (a change reruns the rule)."""
    node = config
    for key in keys:
        node = node[key]
    return json.dumps(node, sort_keys=True, separators=(",", ":"))


def scale_source_json():
    """JSON of what scales the cloud, for the ellipse stage's size check: the board (photos)
    or input.scan_units (a scan)."""
    inp = config["input"]
    if inp.get("scan"):
        source = {"kind": "scan", "scan_units": inp["scan_units"]}
    else:
        source = {"kind": "board", "board": config["board"]}
    return json.dumps(source, sort_keys=True, separators=(",", ":"))


def reconstruction_source(wildcards):
    """The photos folder or the scan file the reconstruction reads."""
    inp = config["input"]
    return inp["scan"] if inp.get("scan") else inp["photos"]


# Automatic landmarks (rules/reconstruction.smk, docs/landmarks.md): the crop keys and the ellipse
# range left at "auto" (the default) come from results/{case}/landmarks.json.
LANDMARKS_JSON = f"results/{CASE}/landmarks.json"
_CROP = config["crop"]
CROP_AUTO = _CROP == "auto" or any(_CROP[k] == "auto" for k in ("base_mm", "planes"))
RANGE_AUTO = any(config["ellipses"][k] == "auto" for k in ("from_mm", "to_mm"))
NEEDS_LANDMARKS = CROP_AUTO or RANGE_AUTO
CROP_INPUTS = {"points": f"results/{CASE}/reconstruction/points.ply"}
if CROP_AUTO:
    CROP_INPUTS["landmarks"] = LANDMARKS_JSON


def benchmark_tsv(rule):
    """Where Snakemake's `benchmark:` of a rule goes (wall time, memory, I/O per run; a log, not an artefact)."""
    return f"logs/{CASE}/benchmarks/{rule}.tsv"


def landmarks_arg(wildcards, input):
    """`--landmarks PATH` for a rule whose input has landmarks.json, else nothing."""
    return f"--landmarks {input.landmarks}" if "landmarks" in input.keys() else ""
