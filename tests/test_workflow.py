"""The workflow end to end on the bundled synthetic arm, plus `snakemake -n` and `--lint`.

The end-to-end run uses a small design sweep (one ζ, one n, one w) with
automatic selection, so every rule of the workflow runs once.  Its outputs are
checked against the dataset's exact ground truth and read back by independent
readers (tests/print_job.py).  A second complete run of the same config in another
folder must give byte-identical artefacts.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import DATA, REPO, env_with_venv
from print_job import fold_edge_strain, intersection_volume_mm3, mesh_volume_mm3, read_3mf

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
    # a copy of the bundled photos, so a test may overwrite one in place
    photos = workdir / "photos"
    if not photos.exists():
        shutil.copytree(DATA / "images", photos)
    cfg["input"]["photos"] = str(photos)
    cfg.setdefault("design", {})["select"] = "auto"
    # n = 7: a 5-sided shell stands off the bundled forearm by 4 mm or more on its own, more than
    # the default 3 mm clearance allows (docs/fit.md), so the sweep would rightly pick none
    cfg["sweep"] = {"cuts": [7], "polygon_degrees": [7], "weights": [[10, 1]], "shards": 2}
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


@pytest.fixture(scope="module")
def e2e_again(e2e, tmp_path_factory):
    """The same config run from the photos once more, in another folder (nothing shared but the inputs)."""
    workdir = tmp_path_factory.mktemp("e2e_again")
    config = _ci_config(workdir)
    _snakemake("--cores", "2", "--configfile", str(config), "--directory", str(workdir))
    return workdir / "results" / CASE


# What a print shop, an auditor or a cache compares: every file but figures, logs and report.json
# (which holds run times and machine facts).  PNG renders are left out: they go through the
# renderer's floating point, not ours.
COMPARED_SUFFIXES = {".3mf", ".fold", ".svg", ".json", ".ply", ".stl", ".csv", ".md", ".bin", ".txt"}


# The sweep's shard tables are intermediate files that carry each design's run time for the
# gather's sweep/report.json; designs.csv, made from them, is compared.
NOT_COMPARED = ("sweep/shards/",)


def _artefacts(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.suffix in COMPARED_SUFFIXES and p.name != "report.json"
            and not str(p.relative_to(root)).startswith(NOT_COMPARED)}


def _without_timings(data):
    """report.json without its run facts: every key that holds seconds (``*_s``) or timings."""
    if isinstance(data, dict):
        return {k: _without_timings(v) for k, v in data.items() if not k.endswith("_s") and "timing" not in k}
    if isinstance(data, list):
        return [_without_timings(v) for v in data]
    return data


def _first_difference(a, b, path="") -> str:
    """Where two JSON values first differ (for a readable failure)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{path}.{k}")
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            if x != y:
                return _first_difference(x, y, f"{path}[{i}]")
    return f"{path}: {str(a)[:80]} != {str(b)[:80]}"


@pytest.mark.slow
def test_e2e_two_runs_from_photos_give_byte_identical_artefacts(e2e, e2e_again):
    first, second = _artefacts(e2e), _artefacts(e2e_again)
    assert set(first) == set(second)
    for must in ("fabrication/orthosis.3mf", "design/crease_pattern.fold", "design/crease_pattern.svg",
                 "design/design.json", "ellipses.json", "sweep/selected.json", "fabrication/ticket.json"):
        assert must in first, must
    differ = sorted(k for k in first if first[k] != second[k])
    detail = [_first_difference(json.loads(first[k]), json.loads(second[k]), k) for k in differ
              if k.endswith((".json", ".fold"))]
    assert differ == [], f"differ between two runs of the same photos: {differ}; {detail}"
    # report.json keeps the run times; the rest of it is the same too
    for rel in ("reconstruction/report.json", "sweep/report.json"):
        a, b = (json.loads((r / rel).read_text()) for r in (e2e, e2e_again))
        assert _without_timings(a) == _without_timings(b), rel


@pytest.mark.slow
def test_e2e_artefacts_hold_no_run_facts_or_local_paths(e2e):
    from pipeline.io import RUN_FACT_KEYS

    workdir = str(e2e.parents[1])
    for rel, data in _artefacts(e2e).items():
        text = data.decode("latin-1")
        assert workdir not in text, f"{rel} holds the working folder's absolute path"
        if rel.endswith((".json", ".fold")) or rel.endswith(".3mf"):
            for key in RUN_FACT_KEYS:
                assert f'"{key}"' not in text, f"{rel} holds the run fact {key}"
    meta = read_3mf(e2e / "fabrication" / "orthosis.3mf")["metadata"]
    assert all("runtime" not in (v or "") for v in meta.values())


@pytest.fixture(scope="module")
def print_job(e2e):
    return read_3mf(e2e / "fabrication" / "orthosis.3mf"), json.loads((e2e / "fabrication" / "ticket.json").read_text())


@pytest.mark.slow
def test_e2e_print_job_materials_and_bodies(print_job, e2e):
    job, ticket = print_job
    cfg = yaml.safe_load((e2e.parents[1] / "ci.yaml").read_text())
    assert job["unit"] == "millimeter"
    assert [name for name, _ in job["materials"]] == ["VeroWhitePlus", "Agilus30Black"]
    by_material = {o.material: o for o in job["objects"]}
    assert len(job["objects"]) == 2 and set(by_material) == {"VeroWhitePlus", "Agilus30Black"}
    assert "VeroWhitePlus" in by_material["VeroWhitePlus"].name and "Agilus30Black" in by_material["Agilus30Black"].name
    rows = {r["material"]: r for r in ticket["materials"]}
    for material, obj in by_material.items():
        volume = mesh_volume_mm3(obj.vertices_mm, obj.triangles)
        assert volume == pytest.approx(rows[material]["volume_mm3"], rel=0.01), material
    both, union = intersection_volume_mm3(by_material["VeroWhitePlus"], by_material["Agilus30Black"])
    assert both <= 1e-6 * union
    # flat on the tray: the whole sheet lies between z = 0 and the thickness, inside the tray, in
    # flat layers: the sheet's faces, and with a membrane hinge the membrane's top
    fab = ticket["fabrication_options"]
    thickness = cfg.get("fabrication", {}).get("thickness_mm", fab["thickness_mm"])   # the minimal config has none
    assert fab["thickness_mm"] == thickness
    levels = [0.0, thickness] + ([fab["hinge_thickness_mm"]] if fab["hinge"] == "membrane" else [])
    tray = np.array(ticket["printer"]["tray_mm"], dtype=float)
    lo = np.min([o.vertices_mm.min(axis=0) for o in job["objects"]], axis=0)
    hi = np.max([o.vertices_mm.max(axis=0) for o in job["objects"]], axis=0)
    assert lo[2] == pytest.approx(0.0, abs=1e-4) and hi[2] == pytest.approx(thickness, abs=1e-4)
    assert np.all(lo >= -1e-4) and np.all(hi[:2] <= tray[:2] + 1e-4)
    for obj in job["objects"]:            # every vertex on one of the layers: a flat, layered sheet
        z = obj.vertices_mm[:, 2]
        assert np.all(np.any(np.isclose(z[:, None], levels, atol=1e-4), axis=1)), obj.name
    assert by_material["Agilus30Black"].vertices_mm[:, 2].min() == pytest.approx(0.0, abs=1e-4)


@pytest.mark.slow
def test_e2e_fold_file_within_the_strain_budget(e2e):
    from design.tolerances import FLAT_STRAIN_BUDGET

    strain = fold_edge_strain(e2e / "design" / "crease_pattern.fold")
    assert FLAT_STRAIN_BUDGET == 0.005          # the contract (docs/CONTRACTS.md)
    assert strain.max() <= FLAT_STRAIN_BUDGET + 1e-6, f"worst edge strain {100 * strain.max():.3f} %"


@pytest.mark.slow
def test_e2e_ticket_says_whether_it_holds_the_wrist(e2e):
    """The stiffness section (docs/stiffness.md): computed by CalculiX, all six cases, the linear
    model's mirror pairs equal, the hand's weight read off the same line, vents as the FE chose."""
    ticket = json.loads((e2e / "fabrication" / "ticket.json").read_text())
    record = json.loads((e2e / "fabrication" / "stiffness.json").read_text())
    st = ticket["stiffness"]
    assert st["engine"] == "CalculiX" and st["engine_version"][0].isdigit()
    assert [c["name"] for c in st["cases"]] == ["flexion", "extension", "radial", "ulnar", "pronation", "supination"]
    cases = {c["name"]: c for c in st["cases"]}
    for c in cases.values():
        assert c["rotation_deg"] > 0 and c["stiffness_nm_per_rad"] > 0 and c["peak_crease_strain"] > 0
        assert c["stiffness_nm_per_rad"] == pytest.approx(c["moment_nm"] / math.radians(c["rotation_deg"]), rel=2e-3)
    for a, b in (("flexion", "extension"), ("radial", "ulnar"), ("pronation", "supination")):
        assert cases[a] == {**cases[b], "name": a}
    worst = max(cases[c]["rotation_deg"] for c in ("flexion", "radial"))
    assert st["hand_weight_rotation_deg"] == pytest.approx(worst * 0.3 / 2.0, rel=2e-3)
    ok = (st["hand_weight_rotation_deg"] <= st["target"]["hand_weight_max_deg"]
          and worst <= st["target"]["bending_max_deg"]
          and cases["pronation"]["rotation_deg"] <= st["target"]["torsion_max_deg"])
    assert st["ok"] == (ok and all(st["checks"].values()))
    assert ("holds the wrist" if st["ok"] else "does NOT immobilise") in st["verdict"]
    # the default membrane print does not hold the wrist; the same design as a strained joint is several times
    # stiffer, holds it exactly when none of its checks fails, and the verdict names it (with the settings it
    # needs when it holds; on the bundled case's full grid it does: docs/stiffness.md)
    assert not st["ok"] and st["frontier"][0]["hinge"] == "membrane" and st["frontier"][0]["min_crease_margin"] >= 0
    full = next(p for p in st["frontier"] if p["hinge"] == "full")
    assert full["holds_the_wrist"] == (full["fails"] == []) and full["min_crease_margin"] >= 0
    assert full["bending_stiffness_nm_per_rad"] > 3 * st["frontier"][0]["bending_stiffness_nm_per_rad"]
    assert "the same design with the full hinge turns" in st["verdict"]
    assert ("set fabrication.hinge: full" in st["verdict"]) == full["holds_the_wrist"]
    # each closure pair has its fastener's force, and its bearing stress follows from it as documented
    fa = st["fasteners"]
    assert fa["count"] == ticket["closure"]["pairs"] == len(record["fasteners"]["per_fastener"]) > 0
    assert fa["bearing_stress_mpa"] == pytest.approx(
        fa["bearing_concentration"] * fa["max_shear_n"] / (fa["feature_mm"] * fa["rigid_thickness_mm"]), rel=2e-3)
    for c in cases.values():        # read outside the ties' zone: never above the raw peak there
        assert 0 < c["max_panel_stress_mpa"] <= c["max_panel_stress_at_constraints_mpa"]
        assert c["max_fastener_force_n"] > 0
    assert st["ventilation"]["count"] == len(record["ventilation"]["holes"]) > 0
    md = (e2e / "fabrication" / "ticket.md").read_text()
    assert "## Does it hold the wrist?" in md and "| flexion | 2 |" in md and "**No**" in md
    assert f"closure: {fa['count']} fastener(s) carry up to" in md
    assert (e2e / "figures" / "stiffness.png").stat().st_size > 10_000
    # the sweep's reduced estimate of this design beside the FE (docs/stiffness.md: calibrated on ζ = 5
    # and 6 designs; this one has ζ = 7, outside that set, so the bound is wider than the stated error)
    se = st["sweep_estimate"]
    assert se["fe_bending_deg"] == worst and se["fe_torsion_deg"] == cases["pronation"]["rotation_deg"]
    assert abs(se["bending_error"]) < 0.15 and abs(se["torsion_error"]) < 0.3, se
    assert "the sweep ranked designs by a reduced model's estimate" in md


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
def test_e2e_landmarks_on_the_photos_are_close_to_the_hand_set_crop(e2e, ground_truth):
    """The default config holds only case, input and board: the crop and the range come from the landmarks
    found on the reconstruction, and they land next to the crop the synthetic arm was built around."""
    doc = json.loads((e2e / "landmarks.json").read_text())
    assert list(doc) == ["crop", "ellipses", "landmarks", "warnings"] and doc["warnings"] == []
    hand = {p["name"]: p for p in ground_truth["crop"]["planes"]}
    auto = {p["name"]: p for p in doc["crop"]["planes"]}
    assert abs(doc["crop"]["base_mm"] - ground_truth["crop"]["base_mm"]) <= 5
    assert abs(auto["fingers"]["point_mm"][2] - hand["fingers"]["point_mm"][2]) <= 8
    n_hand = np.asarray(hand["thumb"]["normal"]) / np.linalg.norm(hand["thumb"]["normal"])
    assert abs(np.subtract(auto["thumb"]["point_mm"], hand["thumb"]["point_mm"]) @ n_hand) <= 10   # near that plane
    assert np.dot(auto["thumb"]["normal"], n_hand) >= 0.85                                         # within ~30 deg
    assert abs(doc["ellipses"]["from_mm"] - 30) <= 5 and abs(doc["ellipses"]["to_mm"] - 250) <= 10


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
    # a value only the fabrication stage reads (the tray's margin): only it (and its report figures) reruns
    jobs = _rerun_jobs(workdir, cfg, ("fabrication", "printer", "margin_mm"), 8)
    assert "fabricate" in jobs and jobs <= {"fabricate", "report_fabrication", "all"}, jobs
    # the closure's holes shape the print the stiffness model folds: the FE reruns with it, nothing upstream
    jobs = _rerun_jobs(workdir, cfg, ("fabrication", "closure", "hole_diameter_mm"), 4)
    assert {"stiffness", "fabricate"} <= jobs <= {"stiffness", "fabricate", "report_fabrication", "all"}, jobs
    # a stiffness key reruns the FE and the ticket only
    jobs = _rerun_jobs(workdir, cfg, ("stiffness", "target", "bending_max_deg"), 10)
    assert {"stiffness", "fabricate"} <= jobs <= {"stiffness", "fabricate", "report_fabrication", "all"}, jobs
    # the minimum crease width also decides which designs are printable, so the gather re-scores
    # the sweep (its shards, the 36,876 optimisations, do not rerun) and the design follows
    jobs = _rerun_jobs(workdir, cfg, ("fabrication", "crease_width_mm"), 2.5)
    assert {"sweep_gather", "fabricate"} <= jobs and "sweep_shard" not in jobs and "reconstruct" not in jobs, jobs


@pytest.mark.slow
def test_e2e_a_photo_overwritten_in_place_keeping_name_and_mtime_plans_the_reconstruction(e2e):
    workdir = e2e.parents[1]
    first, other = sorted((workdir / "photos").iterdir())[:2]
    st, original = first.stat(), first.read_bytes()
    try:
        first.write_bytes(other.read_bytes())
        os.utime(first, ns=(st.st_atime_ns, st.st_mtime_ns))
        proc = _snakemake("-n", "--configfile", str(workdir / "ci.yaml"), "--directory", str(workdir))
        jobs = _dry_run_jobs(proc.stdout + proc.stderr)
        assert "reconstruct" in jobs, proc.stdout[-3000:]
    finally:
        first.write_bytes(original)
        os.utime(first, ns=(st.st_atime_ns, st.st_mtime_ns))
    proc = _snakemake("-n", "--configfile", str(workdir / "ci.yaml"), "--directory", str(workdir))
    assert "Nothing to be done" in proc.stdout + proc.stderr


def _dry_run_jobs(text: str) -> set:
    return {line.split()[-1].rstrip(":") for line in text.splitlines() if line.startswith(("rule ", "localrule "))}


def _rerun_jobs(workdir: Path, cfg: dict, key: tuple, value) -> set:
    """Rules `snakemake -n` would run after setting config[key...] = value."""
    import copy

    changed_cfg = copy.deepcopy(cfg)
    node = changed_cfg
    for k in key[:-1]:
        node = node.setdefault(k, {})
    node[key[-1]] = value
    changed = workdir / "ci_changed.yaml"
    changed.write_text(yaml.safe_dump(changed_cfg, sort_keys=False))
    proc = _snakemake("-n", "--configfile", str(changed), "--directory", str(workdir))
    text = proc.stdout + proc.stderr
    return {line.split()[-1].rstrip(":") for line in text.splitlines() if line.startswith(("rule ", "localrule "))}
