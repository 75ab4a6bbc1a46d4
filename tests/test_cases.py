"""Many patients in one run: the case sheet (pipeline/cases.py) and the {case} wildcard.

The sheet's rules (merging, one-line errors naming the sheet's line) are checked directly; a slow
test runs three cases, three scans of three arms in two frames and units, through the whole
workflow in one `snakemake` invocation, and checks that each case gets its own print, that a
case built in the sheet is byte for byte the case built alone from a single-case config, and that
a second invocation has nothing to do.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml

from conftest import REPO, env_with_venv
from pipeline.cases import read_case_sheet, workflow_cases
from pipeline.errors import InputError

HEADER = "case\tphotos\tscan\tscan_units\talign\tboard\toverrides\n"
SWEEP = "{sweep: {cuts: [7], polygon_degrees: [7], weights: [[10, 1]], shards: 1}}"


def _scan(path, n=2000, seed=0):
    import trimesh

    rng = np.random.default_rng(seed)
    trimesh.PointCloud(rng.normal(size=(n, 3)) * 30 + [0, 0, 150]).export(path)
    return path


def test_each_row_is_the_shared_config_with_the_row_on_top(tmp_path):
    scan = _scan(tmp_path / "a.ply")
    (tmp_path / "cases.tsv").write_text(
        HEADER + f"a\t\t{scan}\tm\tkeep\t\t{{sweep: {{shards: 3}}, design: {{clearance_mm: 2}}}}\n"
        + f"b\t\t{scan}\t\t\t\t\n")
    cases = workflow_cases({"cases": "cases.tsv", "sweep": {"shards": 5, "limit": 10}}, "c.yaml", base_dir=tmp_path)
    assert list(cases) == ["a", "b"]
    a, b = cases["a"], cases["b"]
    assert a["input"]["scan_units"] == "m" and b["input"]["scan_units"] == "mm"     # the schema's default
    assert a["sweep"]["shards"] == 3 and b["sweep"]["shards"] == 5                  # row over shared
    assert a["sweep"]["limit"] == b["sweep"]["limit"] == 10                         # shared keys kept
    assert a["design"]["clearance_mm"] == 2 and b["design"]["clearance_mm"] != 2


def test_a_single_case_config_is_one_case(tmp_path):
    scan = _scan(tmp_path / "a.ply")
    cases = workflow_cases({"case": "solo", "input": {"scan": str(scan)}}, "solo.yaml")
    assert list(cases) == ["solo"] and cases["solo"]["crop"] == "auto"


@pytest.mark.parametrize("sheet, message", [
    (HEADER + "a\t\tSCAN\t\t\t\t\na\t\tSCAN\t\t\t\t\n", r"cases.tsv:3: case 'a' is given twice"),
    ("case\tphoto\na\tx\n", r"cases.tsv:1: column 'photo' is not accepted; expected a header"),
    (HEADER + "a\t\tSCAN\t\t\t[1, 2]\t\n", r"cases.tsv:2: column board: '\[1, 2\]' is not accepted; expected a YAML"),
    (HEADER + "a\t\tSCAN\t\t\t\t{input: {scan: x}}\n", r"cases.tsv:2: column overrides: key 'input' is not accepted"),
    (HEADER + "a\t\tSCAN\tfurlongs\t\t\t\n", r"cases.tsv:2 \(case a\): input.scan_units"),
    (HEADER + "\t\tSCAN\t\t\t\t\n", r"cases.tsv:2: column case is empty"),
    (HEADER, r"cases.tsv: no case rows under the header"),
])
def test_a_bad_sheet_gets_one_line_naming_its_line(tmp_path, sheet, message):
    scan = _scan(tmp_path / "a.ply")
    (tmp_path / "cases.tsv").write_text(sheet.replace("SCAN", str(scan)))
    with pytest.raises(InputError, match=message) as err:
        workflow_cases({"cases": "cases.tsv"}, "c.yaml", base_dir=tmp_path)
    assert "\n" not in str(err.value)


def test_a_missing_sheet_and_case_keys_beside_a_sheet_are_refused(tmp_path):
    with pytest.raises(InputError, match="nope.tsv: case sheet not found"):
        read_case_sheet(tmp_path / "nope.tsv")
    with pytest.raises(InputError, match=r"c.yaml: case: is not accepted beside cases"):
        workflow_cases({"cases": "x.tsv", "case": "a"}, "c.yaml", base_dir=tmp_path)


def test_a_bad_sheet_stops_the_workflow_in_one_line(tmp_path):
    (tmp_path / "cases.tsv").write_text("case\tphoto\na\tx\n")
    (tmp_path / "c.yaml").write_text("cases: cases.tsv\n")
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "-n",
                           "--configfile", str(tmp_path / "c.yaml"), "--directory", str(tmp_path)],
                          cwd=REPO, capture_output=True, text=True, env=env_with_venv())
    assert proc.returncode != 0
    assert "error: cases.tsv:1: column 'photo' is not accepted" in proc.stderr
    assert not (tmp_path / "results").exists()


# -- three cases in one run ------------------------------------------------------------------------
def _rotation(axis, angle_deg) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    t = np.radians(angle_deg)
    return np.eye(3) + np.sin(t) * kx + (1 - np.cos(t)) * kx @ kx


# name -> (variant arguments, scan rotation, units, align, file offset mm)
ARMS = {
    "slim_left": (dict(scale_xy=0.9, scale_z=0.94, side="left"), _rotation([0.4, 1.0, 0.1], 160.0), "m", "auto",
                  [120.0, -40.0, 75.0]),
    "broad_right": (dict(scale_xy=1.1, scale_z=1.06, side="right"), np.eye(3), "mm", "keep", [0.0, 0.0, 0.0]),
    "mid_right": (dict(scale_xy=1.0, scale_z=1.0, side="right"), np.eye(3), "mm", "keep", [0.0, 0.0, 0.0]),
}
ARTEFACTS = ("fabrication/orthosis.3mf", "fabrication/ticket.json", "fabrication/ticket.md",
             "design/design.json", "design/crease_pattern.fold", "design/crease_pattern.svg",
             "sweep/selected.json", "ellipses.json", "landmarks.json", "crop.json")


def _snakemake(work, config, *targets):
    return subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--cores", "2",
                           "--configfile", str(config), "--directory", str(work), *targets],
                          cwd=REPO, capture_output=True, text=True, env=env_with_venv())


@pytest.fixture(scope="module")
def three_cases(tmp_path_factory):
    import trimesh

    from reconstruction.synthetic import arm_variants as av

    work = tmp_path_factory.mktemp("three_cases")
    rows = []
    for name, (kw, rotation, units, align, offset) in ARMS.items():
        sample = av.sample_arm(av.ArmVariant(name, **kw), density_per_mm2=0.5, noise_mm=0.3, seed=31)
        scale = {"mm": 1.0, "m": 1e-3}[units]
        trimesh.PointCloud((sample["points"] @ rotation.T + np.asarray(offset)) * scale).export(work / f"{name}.ply")
        rows.append(f"{name}\t\t{name}.ply\t{units}\t{align}\t\t{SWEEP}\n")
    (work / "cases.tsv").write_text("# three patients\n" + HEADER + "".join(rows))
    (work / "config.yaml").write_text("cases: cases.tsv\n")
    proc = _snakemake(work, work / "config.yaml")
    assert proc.returncode == 0, proc.stderr[-4000:]
    return work


@pytest.mark.slow
def test_three_cases_in_one_run_each_get_their_print(three_cases):
    for name, (_, _, units, align, _) in ARMS.items():
        out = three_cases / "results" / name
        ticket = json.loads((out / "fabrication" / "ticket.json").read_text())
        assert ticket["fold_check"]["ok"] and ticket["fold_check"]["folded_solid"]["ok"], name
        source = json.loads((out / "reconstruction" / "report.json").read_text())["source"]
        assert source["units"] == units and source["align"] == align, (name, source)
        assert (three_cases / "logs" / name / "fabrication.log").is_file()
    # the slim arm is the slim one, so the cases did not share anything by mistake
    circ = {n: json.loads((three_cases / "results" / n / "ellipses.json").read_text())["size_check"]["largest"]
            ["circumference_mm"] for n in ARMS}
    assert circ["slim_left"] < circ["mid_right"] < circ["broad_right"], circ


@pytest.mark.slow
def test_a_case_of_the_sheet_is_the_case_built_alone(three_cases, tmp_path):
    name = "broad_right"
    shutil.copy(three_cases / f"{name}.ply", tmp_path / f"{name}.ply")
    (tmp_path / "solo.yaml").write_text(yaml.safe_dump({"case": name, "sweep": yaml.safe_load(SWEEP)["sweep"],
                                                        "input": {"scan": f"{name}.ply", "scan_units": "mm",
                                                                  "align": "keep"}}))
    proc = _snakemake(tmp_path, tmp_path / "solo.yaml", f"results/{name}/fabrication/ticket.json")
    assert proc.returncode == 0, proc.stderr[-4000:]
    for rel in ARTEFACTS:
        a, b = (three_cases / "results" / name / rel).read_bytes(), (tmp_path / "results" / name / rel).read_bytes()
        assert a == b, rel


@pytest.mark.slow
def test_a_second_run_of_the_sheet_has_nothing_to_do(three_cases):
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "-n",
                           "--configfile", str(three_cases / "config.yaml"), "--directory", str(three_cases)],
                          cwd=REPO, capture_output=True, text=True, env=env_with_venv())
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Nothing to be done" in proc.stdout + proc.stderr
