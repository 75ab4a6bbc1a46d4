"""The Slurm profile against a real one-node Slurm cluster (make slurm-test).

Runs tests/slurm/run_local_slurm.sh: installs Debian's slurm-wlm pieces, MUNGE
and MariaDB if needed, starts a private one-node cluster, runs a 24-design
sweep of three cases with `snakemake --workflow-profile profiles/slurm` and checks with sacct
that, for three cases in one invocation, the six shard jobs and three gather jobs
completed on this node.  Needs root
and a few minutes, so it runs only when asked for:

    ORTHOSIS_SLURM_TEST=1 .venv/bin/python -m pytest -m slurm tests/test_sweep_slurm.py
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slurm
@pytest.mark.skipif(os.environ.get("ORTHOSIS_SLURM_TEST") != "1", reason="set ORTHOSIS_SLURM_TEST=1 (make slurm-test)")
@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="needs root for apt-get and the daemons")
def test_sweep_runs_on_a_local_slurm_cluster():
    env = dict(os.environ, PYTHON=sys.executable)
    proc = subprocess.run(["bash", str(REPO / "tests/slurm/run_local_slurm.sh")], env=env, capture_output=True,
                          text=True, timeout=900)
    print(proc.stdout[-4000:])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "PASS: 3 cases: 6 shard jobs and 3 gather jobs COMPLETED" in proc.stdout
