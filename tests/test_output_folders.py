"""Nothing is deleted before it is checked: unsafe output locations are refused when the workflow
starts, before Snakemake removes any old output (stagegraph.check_output_folders)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import trimesh
import yaml

import stagegraph
from conftest import REPO, env_with_venv


def _case(tmp_path):
    rng = np.random.default_rng(0)
    trimesh.PointCloud(rng.normal(size=(3000, 3)) * [30, 30, 80] + [0, 0, 150]).export(tmp_path / "scan.ply")
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({"case": "c", "input": {"scan": "scan.ply"}}))


def _run(tmp_path):
    return subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--cores", "1",
                           "--configfile", str(tmp_path / "c.yaml"), "--directory", str(tmp_path),
                           "results/c/reconstruction/points.ply", "--forcerun", "reconstruct"],
                          cwd=REPO, capture_output=True, text=True, env=env_with_venv())


def _old_outputs(folder):
    folder.mkdir(parents=True)
    (folder / "points.ply").write_bytes(b"old points")
    (folder / "report.json").write_text("{}")
    (folder / "sparse").mkdir()
    (folder / "sparse" / "cameras.bin").write_bytes(b"old model")
    return {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_a_foreign_file_in_an_owned_folder_stops_the_run_and_every_old_output_survives(tmp_path):
    _case(tmp_path)
    old = _old_outputs(tmp_path / "results" / "c" / "reconstruction")
    (tmp_path / "results/c/reconstruction/notes.txt").write_text("the clinician's notes")
    proc = _run(tmp_path)
    assert proc.returncode != 0
    assert "results/c/reconstruction: refusing to replace this folder: it holds 'notes.txt'" in proc.stderr
    assert {p: p.read_bytes() for p in old} == old


def test_a_link_leading_out_of_results_stops_the_run_and_the_outside_folder_survives(tmp_path):
    _case(tmp_path)
    outside = tmp_path / "elsewhere"
    old = _old_outputs(outside)
    (tmp_path / "results" / "c").mkdir(parents=True)
    (tmp_path / "results" / "c" / "reconstruction").symlink_to(outside)
    proc = _run(tmp_path)
    assert proc.returncode != 0
    assert "results/c/reconstruction: refusing to replace a symbolic link" in proc.stderr
    assert {p: p.read_bytes() for p in old} == old


def test_a_case_folder_linked_out_of_results_is_refused(tmp_path):
    _case(tmp_path)
    outside = tmp_path / "elsewhere"
    old = _old_outputs(outside / "reconstruction")
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "c").symlink_to(outside)
    proc = _run(tmp_path)
    assert proc.returncode != 0 and "it is not a folder below results/" in proc.stderr
    assert {p: p.read_bytes() for p in old} == old


def test_the_graph_knows_what_the_reconstruction_writes():
    from reconstruction.reconstruct import RECONSTRUCTION_ENTRIES

    assert stagegraph.OWNED_FOLDERS["results/{case}/reconstruction"] == tuple(RECONSTRUCTION_ENTRIES)


def _outputs(folder):
    return {p: p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_rerun_that_fails_its_check_keeps_every_old_output_byte_for_byte(tmp_path):
    """Snakemake deletes a job's outputs before it runs unless they are flagged update(); the
    workflow flags all of them, so a rerun refused by the stage's own check restores them."""
    _case(tmp_path)
    first = _run(tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    old = _outputs(tmp_path / "results" / "c" / "reconstruction")
    assert len(old) >= 3
    # the same cloud read in metres is 400 m across: the stage refuses it, after Snakemake has begun the job
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({"case": "c", "input": {"scan": "scan.ply", "scan_units": "m"}}))
    failed = _run(tmp_path)
    assert failed.returncode != 0
    assert "error: input.scan_units:" in failed.stderr, failed.stderr[-3000:]
    assert _outputs(tmp_path / "results" / "c" / "reconstruction") == old
    # and the next successful rerun replaces them (no stale backup is left behind to be restored later)
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({"case": "c", "input": {"scan": "scan.ply"}}))
    again = _run(tmp_path)
    assert again.returncode == 0, again.stderr[-3000:]
    assert set(_outputs(tmp_path / "results" / "c" / "reconstruction")) == set(old)
