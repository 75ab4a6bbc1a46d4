"""The reconstruction's input is judged by content: a photo or scan replaced in place, under its
old name and with its old mtime, still reruns the reconstruction; an unchanged rerun does nothing."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import trimesh
import yaml

import stagegraph
from conftest import REPO, env_with_venv

PHOTOS = REPO / "data" / "synthetic_arm" / "images"


def _snakemake(work, *args):
    return subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--cores", "1",
                           "--configfile", str(work / "c.yaml"), "--directory", str(work), *args],
                          cwd=REPO, capture_output=True, text=True, env=env_with_venv())


def _replace_keeping_name_and_mtime(path, data: bytes) -> None:
    st = os.stat(path)
    path.write_bytes(data)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def test_a_photo_overwritten_with_another_changes_the_digest_and_nothing_else_does(tmp_path):
    photos = tmp_path / "photos"
    shutil.copytree(PHOTOS, photos)
    names = sorted(p.name for p in photos.iterdir())
    cfg = {"input": {"photos": str(photos)}}
    before = stagegraph.source_digest(cfg)
    assert before == stagegraph.source_digest(cfg)                          # stable
    os.utime(photos / names[0], ns=(1, 1))                                  # an mtime alone: same content
    assert stagegraph.source_digest(cfg) == before
    _replace_keeping_name_and_mtime(photos / names[0], (photos / names[1]).read_bytes())
    assert stagegraph.source_digest(cfg) != before


def test_a_scan_replaced_in_place_reruns_the_reconstruction_and_an_unchanged_one_does_not(tmp_path):
    rng = np.random.default_rng(0)
    trimesh.PointCloud(rng.normal(size=(5000, 3)) * [30, 30, 80] + [0, 0, 150]).export(tmp_path / "scan.ply")
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({"case": "c", "input": {"scan": "scan.ply"}}))
    target = "results/c/reconstruction/points.ply"
    first = _snakemake(tmp_path, target)
    assert first.returncode == 0, first.stderr[-3000:]
    again = _snakemake(tmp_path, "-n", target)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout + again.stderr
    other = tmp_path / "other.ply"
    trimesh.PointCloud(rng.normal(size=(5000, 3)) * [30, 30, 80] + [0, 0, 150]).export(other)
    _replace_keeping_name_and_mtime(tmp_path / "scan.ply", other.read_bytes())
    changed = _snakemake(tmp_path, "-n", target)
    text = changed.stdout + changed.stderr
    assert changed.returncode == 0, text[-3000:]
    assert "rule reconstruct:" in text and "params" in text.split("rule reconstruct:")[1].split("rule ")[0], text
