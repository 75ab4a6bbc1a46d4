"""The workflow end to end on the bundled synthetic arm, plus `snakemake -n` and `--lint`.

The end-to-end run uses a small design sweep (one ζ, one n, one w) with
automatic selection, so every rule of the workflow runs once.  Its outputs are
checked against the dataset's exact ground truth and read back by independent
readers.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import DATA, REPO, env_with_venv

CASE = "ci_arm"


def _snakemake(*args, cwd=REPO, check=True):
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), *args],
                          cwd=cwd, capture_output=True, text=True, env=env_with_venv())
    if check and proc.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(args)} failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-6000:]}")
    return proc


def _ci_config(workdir: Path) -> Path:
    cfg = yaml.safe_load((REPO / "configs" / "config.yaml").read_text())
    cfg["case"] = CASE
    cfg["input"]["photos"] = str(DATA / "images")
    cfg["design"]["select"] = "auto"
    cfg["sweep"] = {"cuts": [7], "polygon_degrees": [5], "weights": [[10, 1]], "shards": 2}
    path = workdir / "ci.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def test_dry_run_shows_the_dag():
    proc = _snakemake("-n", "--quiet", "rules")
    assert "all" in proc.stdout + proc.stderr


# The environment is the pinned .venv (make setup), not per-rule conda
# environments or containers, so that one lint does not apply here.
NOT_APPLICABLE_LINTS = ("Specify a conda environment or container for each rule.",)


def test_lint_reports_nothing_serious():
    proc = _snakemake("--lint", check=False)
    text = proc.stdout + proc.stderr
    titles = [line.strip()[2:].rstrip(":") for line in text.splitlines() if line.strip().startswith("* ")]
    assert titles, "snakemake --lint printed no lints at all: did its output format change?"
    serious = [t for t in titles if not t.startswith(NOT_APPLICABLE_LINTS)]
    assert serious == [], text[-3000:]


@pytest.fixture(scope="module")
def e2e(tmp_path_factory):
    if not (DATA / "ground_truth.json").is_file():
        pytest.skip("bundled dataset missing (make dataset)")
    workdir = tmp_path_factory.mktemp("e2e")
    config = _ci_config(workdir)
    _snakemake("--cores", "2", "--configfile", str(config), "--directory", str(workdir))
    return workdir / "results" / CASE


@pytest.mark.slow
def test_e2e_every_final_output_exists(e2e):
    for rel in ["reconstruction/points.ply", "reconstruction/report.json", "cropped.ply", "ellipses.json",
                "design/design.json", "design/crease_pattern.svg", "design/crease_pattern.fold",
                "sweep/designs.csv", "sweep/selected.json",
                "fabrication/orthosis.3mf", "fabrication/ticket.json"]:
        assert (e2e / rel).is_file(), rel


@pytest.mark.slow
def test_e2e_ellipses_match_ground_truth(e2e, ground_truth):
    fitted = {round(e["height_mm"], 3): e for e in json.loads((e2e / "ellipses.json").read_text())["ellipses"]}
    truth = {round(e["height_mm"], 3): e for e in ground_truth["ellipses"]}
    below_thumb = [h for h in truth if h <= 220 and h in fitted]
    assert len(below_thumb) >= 35
    err = np.array([[fitted[h]["a_mm"] - truth[h]["a_mm"], fitted[h]["b_mm"] - truth[h]["b_mm"]] for h in below_thumb])
    rms = float(np.sqrt(np.mean(err ** 2)))
    print(f"semi-axis RMS error over {len(below_thumb)} heights: {rms:.3f} mm")
    assert rms <= 0.5


@pytest.mark.slow
def test_e2e_auto_selection_feeds_the_design(e2e):
    selected = json.loads((e2e / "sweep" / "selected.json").read_text())
    design = json.loads((e2e / "design" / "design.json").read_text())
    winner = selected["winner"]
    assert design["parameters"]["heights_mm"] == winner["heights_mm"]
    assert design["parameters"]["polygon_degree"] == winner["polygon_degree"]


@pytest.mark.slow
def test_e2e_3mf_strict_read_back(e2e):
    import lib3mf

    wrapper = lib3mf.get_wrapper()
    model = wrapper.CreateModel()
    reader = model.QueryReader("3mf")
    reader.SetStrictModeActive(True)
    reader.ReadFromFile(str(e2e / "fabrication" / "orthosis.3mf"))
    assert reader.GetWarningCount() == 0
    meshes = model.GetMeshObjects()
    count = 0
    while meshes.MoveNext():
        mesh = meshes.GetCurrentMeshObject()
        assert mesh.IsManifoldAndOriented()
        count += 1
    assert count == 2


@pytest.mark.slow
def test_e2e_rerun_is_a_no_op(e2e):
    workdir = e2e.parents[1]
    proc = _snakemake("-n", "--configfile", str(workdir / "ci.yaml"), "--directory", str(workdir))
    assert "Nothing to be done" in proc.stdout + proc.stderr


@pytest.mark.slow
def test_e2e_changing_one_value_reruns_only_what_depends_on_it(e2e):
    workdir = e2e.parents[1]
    cfg = yaml.safe_load((workdir / "ci.yaml").read_text())
    cfg["fabrication"]["crease_width_mm"] = 2.5
    changed = workdir / "ci_changed.yaml"
    changed.write_text(yaml.safe_dump(cfg, sort_keys=False))
    proc = _snakemake("-n", "--configfile", str(changed), "--directory", str(workdir))
    text = proc.stdout + proc.stderr
    jobs = {line.split()[-1].rstrip(":") for line in text.splitlines()
            if line.startswith(("rule ", "localrule "))}
    assert "fabricate" in jobs
    assert jobs <= {"fabricate", "report_fabrication", "all"}, jobs
