"""A read-only results/ or a full disk: one line each, before a run starts or from the stage.

The folders are real file systems: a tmpfs of a few hundred kilobytes (a full disk) and a tmpfs
remounted read-only (which stops root as well, unlike chmod).  Mounting needs root with
CAP_SYS_ADMIN; elsewhere those tests are skipped and the unit tests still run.
"""

from __future__ import annotations

import errno
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from conftest import REPO, env_with_venv
from pipeline import room
from pipeline.errors import InputError


def _mount_tmpfs(where: Path, size_kb: int, read_only: bool = False) -> None:
    where.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(where)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip() or proc.returncode})")
    if read_only:
        subprocess.run(["mount", "-o", "remount,ro", str(where)], check=True)


@pytest.fixture
def mounts():
    made: list[Path] = []

    def mount(where: Path, size_kb: int, read_only: bool = False) -> Path:
        _mount_tmpfs(where, size_kb, read_only)
        made.append(where)
        return where

    yield mount
    for where in reversed(made):
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def _case(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    trimesh.PointCloud(rng.normal(size=(3000, 3)) * [30, 30, 80] + [0, 0, 150]).export(tmp_path / "scan.ply")
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({"case": "c", "input": {"scan": "scan.ply"}}))


def _snakemake(tmp_path: Path, *extra) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--cores", "1",
                           "--configfile", str(tmp_path / "c.yaml"), "--directory", str(tmp_path), *extra,
                           "results/c/reconstruction/points.ply"],
                          cwd=REPO, capture_output=True, text=True, env=env_with_venv(), timeout=600)


def _error_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("error: ")]


# -- the messages themselves ------------------------------------------------------------------
def test_write_errors_a_user_can_fix_get_one_line_naming_the_file_and_others_do_not():
    full = OSError(errno.ENOSPC, "No space left on device", "results/c/points.ply")
    assert room.os_error_line(full) == ("results/c/points.ply: No space left on device; expected free space on "
                                        "that disk, or point the working directory elsewhere")
    ro = room.os_error_line(OSError(errno.EROFS, "Read-only file system", "results/c"))
    assert ro.startswith("results/c: Read-only file system; expected a folder on a writable file system")
    assert room.os_error_line(OSError(errno.ENOENT, "No such file or directory", "x")) is None
    assert room.os_error_line(OSError(errno.ENOSPC, "No space left on device")).startswith("an output file:")


def test_the_space_a_case_asks_for_grows_with_its_photos(tmp_path):
    (tmp_path / "photos").mkdir()
    for k in range(3):
        (tmp_path / "photos" / f"{k}.jpg").write_bytes(b"x" * 1000)
    assert room.need_bytes_for(tmp_path / "photos") == room.MIN_FREE_BYTES + room.SOURCE_FACTOR * 3000
    assert room.need_bytes_for(None) == room.MIN_FREE_BYTES
    assert room.need_bytes_for(tmp_path / "missing.ply") == room.MIN_FREE_BYTES


def test_check_room_passes_a_writable_folder_with_room_and_names_a_missing_one_by_its_parent(tmp_path):
    room.check_room(tmp_path / "not" / "yet", need_bytes=1)        # created later: its parent is what counts
    with pytest.raises(InputError, match=r"only [\d.]+ MB free on its file system; a run needs at least"):
        room.check_room(tmp_path, need_bytes=1 << 62)


# -- real file systems ------------------------------------------------------------------------
def test_a_full_disk_stops_the_workflow_in_one_line_before_any_stage(tmp_path, mounts):
    _case(tmp_path)
    mounts(tmp_path / "results", 512)
    proc = _snakemake(tmp_path)
    assert proc.returncode != 0
    lines = _error_lines(proc.stderr)
    assert len(lines) == 1, proc.stderr[-3000:]
    assert lines[0].startswith("error: results: only 0.5 MB free on its file system; a run needs at least 256 MB"), lines
    assert not any((tmp_path / "results").iterdir())                     # nothing written
    assert "rule reconstruct" not in proc.stdout + proc.stderr


def test_a_read_only_results_folder_stops_the_workflow_in_one_line_and_a_dry_run_still_plans(tmp_path, mounts):
    _case(tmp_path)
    mounts(tmp_path / "results", 1024, read_only=True)
    proc = _snakemake(tmp_path)
    assert proc.returncode != 0
    lines = _error_lines(proc.stderr)
    assert len(lines) == 1, proc.stderr[-3000:]
    assert lines[0].startswith("error: results: cannot write ") and "(read-only file system)" in lines[0], lines
    dry = _snakemake(tmp_path, "-n")
    assert dry.returncode == 0 and "reconstruct" in dry.stdout, dry.stderr[-3000:]


def test_a_stage_run_by_hand_onto_a_full_disk_says_so_in_one_line_and_leaves_nothing(tmp_path, mounts):
    """No start check by hand: the write itself fails, and the command line names the file."""
    results = mounts(tmp_path / "results", 256)
    proc = subprocess.run([sys.executable, "-m", "orthosis.cli", "reconstruct", "--input",
                           f'{{"scan": "{REPO / "data/synthetic_arm/arm_mesh.ply"}"}}', "--out",
                           "results/c/reconstruction"], cwd=tmp_path, capture_output=True, text=True,
                          env=env_with_venv(), timeout=600)
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = _error_lines(proc.stderr)
    assert len(lines) == 1 and "No space left on device; expected free space on that disk" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not [p for p in results.rglob("*") if p.is_file()]             # no partial output
