"""A changed config key reruns the stages that read it and what follows, nothing else: every rule's
arguments are a params value Snakemake compares with the one it stored (stagegraph, common.smk)."""

from __future__ import annotations

import subprocess
import sys

import yaml

from conftest import DATA, REPO, env_with_venv

TARGET = "results/c/ellipses.json"


def _snakemake(work, config, *args):
    (work / "c.yaml").write_text(yaml.safe_dump(config))
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--cores", "2",
                           TARGET, *args, "--configfile", str(work / "c.yaml"), "--directory", str(work)],
                          cwd=REPO, capture_output=True, text=True, env=env_with_venv())
    assert proc.returncode == 0, proc.stderr[-3000:]
    return {line.split()[-1].rstrip(":") for line in (proc.stdout + proc.stderr).splitlines()
            if line.startswith(("rule ", "localrule "))}


def test_a_changed_key_reruns_what_reads_it_and_nothing_upstream(tmp_path):
    config = {"case": "c", "input": {"scan": str(DATA / "arm_mesh.ply")}}
    assert {"reconstruct", "landmarks", "crop", "ellipses"} <= _snakemake(tmp_path, config)
    assert _snakemake(tmp_path, config, "-n") == set()                                   # nothing changed
    assert _snakemake(tmp_path, {**config, "ellipses": {"min_points": 40}}, "-n") == {"ellipses"}
    assert _snakemake(tmp_path, {**config, "crop": {"base_mm": 35}}, "-n") == {"landmarks", "crop", "ellipses"}
    assert _snakemake(tmp_path, {**config, "reconstruction": {"seed": 1}}, "-n") == {
        "reconstruct", "landmarks", "crop", "ellipses"}
