"""What a hostile or careless input can reach: case names, output folders, staging folders, logs.

Every test drives the real command line (``orthosis``) or Snakemake on a temporary copy of
the project (its tracked files), so a bug can only harm the copy.  The input is the bundled
synthetic arm's mesh as a scan (no COLMAP), which keeps each run to seconds.

* ``case: ..`` is refused before anything runs, and the source tree is byte-identical after;
  no stage replaces a folder outside results/ or logs/, nor one holding files it does not write.
* Staging folders of a killed reconstruction are removed by the next run; those of a live
  process, of another host or of another output are left alone.
* A stage's one ``error: ...`` line reaches the rule's log as well as stderr.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import REPO, env_with_venv

SCAN = "data/synthetic_arm/arm_mesh.ply"
ORTHOSIS = [sys.executable, "-m", "orthosis.cli"]
CASE_REFUSAL = ("is not a plain folder name; expected 1 to 100 letters, digits, '_', '-' or '.', "
                "not starting with '.' (outputs go to results/{case}/)")
ENTRIES_TEXT = "images, points.ply, report.json, sparse"        # what reconstruct writes


def _tracked_files() -> list[str]:
    proc = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True)
    if proc.returncode != 0:
        pytest.skip("not a git checkout: cannot list the project's tracked files")
    return [rel for rel in proc.stdout.decode().split("\0") if rel and (REPO / rel).is_file()]


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    """A copy of the project's tracked files (the same .venv interpreter runs it)."""
    dst = tmp_path_factory.mktemp("project")
    for rel in _tracked_files():
        (dst / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / rel, dst / rel)
    return dst


def _hashes(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root`` outside results/, logs/ and .snakemake/."""
    out = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if path.is_file() and rel.split("/")[0] not in {"results", "logs", ".snakemake"}:
            out[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def _config(tmp_path: Path, name: str, case: str, **changes) -> Path:
    """The default config with ``case``, the bundled mesh as a scan and ``changes`` (section -> dict)."""
    cfg = yaml.safe_load((REPO / "configs" / "config.yaml").read_text())
    cfg["case"] = case
    cfg["input"].update({"photos": None, "scan": SCAN, "scan_units": "mm", "align": "keep"})
    cfg.setdefault("design", {})["select"] = "manual"      # no 36,876-design sweep in a test
    for section, values in changes.items():
        cfg.setdefault(section, {}).update(values)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env_with_venv(), timeout=600)


def _snakemake(project: Path, *args) -> subprocess.CompletedProcess:
    return _run([sys.executable, "-m", "snakemake", "--cores", "1", *map(str, args)], project)


def _error_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("error: ")]


def _reconstruct(project: Path, out: str, scan: str = SCAN) -> subprocess.CompletedProcess:
    return _run([*ORTHOSIS, "reconstruct", "--input", f'{{"scan": "{scan}"}}', "--out", out], project)


# -- item 1: `case: ..` and output folders outside results/ ------------------------------------


def test_case_dotdot_is_refused_and_the_source_tree_is_untouched(project, tmp_path):
    before = _hashes(project)
    assert "reconstruction/reconstruct.py" in before and len(before) > 100
    config = _config(tmp_path, "dotdot.yaml", "..")
    proc = _snakemake(project, "--until", "reconstruct", "--configfile", config)
    assert proc.returncode != 0
    assert _error_lines(proc.stderr) == [f"error: {config}: case: '..' {CASE_REFUSAL}"]
    assert _hashes(project) == before                 # no file changed, none added (no ./reconstruct.log)
    assert not (project / "results").exists() and not (project / "logs").exists()


def _main(project: Path, monkeypatch, capsys, *argv: str) -> tuple[int, str]:
    """``orthosis *argv`` run in this process from ``project``: (exit status, stderr)."""
    from orthosis.cli import main

    monkeypatch.chdir(project)
    capsys.readouterr()
    rc = main(list(argv))
    return rc, capsys.readouterr().err


def test_check_config_refuses_case_names_that_are_not_one_folder(project, tmp_path, monkeypatch, capsys):
    for k, case in enumerate(["..", ".", "a/b", "/tmp/x", ".hidden", "x" * 101]):
        config = _config(tmp_path, f"c{k}.yaml", case)
        rc, err = _main(project, monkeypatch, capsys, "check-config", str(config))
        assert rc == 2, case
        assert err.splitlines() == [f"error: {config}: case: {case!r} {CASE_REFUSAL}"], case
    ok = _config(tmp_path, "ok.yaml", "patient-07_left.v2")
    assert _main(project, monkeypatch, capsys, "check-config", str(ok))[0] == 0


def test_reconstruct_never_replaces_a_folder_outside_results_or_logs(project, monkeypatch, capsys):
    before = _hashes(project)
    proc = _reconstruct(project, "reconstruction")      # the package's own folder, through the console
    real = project.resolve() / "reconstruction"
    outside = ("it is not a folder below results/ or logs/ of the working directory "
               f"{project.resolve()}; a stage only replaces its own output folders there (choose another output folder)")
    assert proc.returncode == 2
    assert _error_lines(proc.stderr) == [f"error: reconstruction: refusing to replace {real}: {outside}"]
    for out in ["results/x/../../reconstruction", "../" + project.name]:
        rc, err = _main(project, monkeypatch, capsys, "reconstruct", "--input", f'{{"scan": "{SCAN}"}}', "--out", out)
        assert rc == 2, out
        assert _error_lines(err) == [f"error: {out}: refusing to replace {(project / out).resolve()}: {outside}"]
    link = project / "results" / "link" / "reconstruction"      # a symlink into the source tree
    link.parent.mkdir(parents=True)
    link.symlink_to(project / "reconstruction", target_is_directory=True)
    rc, err = _main(project, monkeypatch, capsys, "reconstruct", "--input", f'{{"scan": "{SCAN}"}}',
                    "--out", "results/link/reconstruction")
    assert rc == 2
    assert _error_lines(err) == ["error: results/link/reconstruction: refusing to replace a symbolic link; "
                                 "expected a real output folder"]
    link.unlink()
    for out in ["/", "results/.."]:
        rc, err = _main(project, monkeypatch, capsys, "reconstruct", "--input", f'{{"scan": "{SCAN}"}}', "--out", out)
        assert rc == 2, out
        assert _error_lines(err) == [f"error: {out}: refusing to replace this folder; expected a named output folder"]
    assert _hashes(project) == before


def test_reconstruct_replaces_its_own_output_but_not_a_folder_with_other_files(project, monkeypatch, capsys):
    out = project / "results" / "own" / "reconstruction"
    args = ["reconstruct", "--input", f'{{"scan": "{SCAN}"}}', "--out", "results/own/reconstruction"]
    assert _main(project, monkeypatch, capsys, *args)[0] == 0
    assert _main(project, monkeypatch, capsys, *args)[0] == 0        # its own output: replaced
    assert sorted(p.name for p in out.iterdir()) == ["points.ply", "report.json", "sparse"]
    (out / "notes.txt").write_text("the therapist's notes")
    points = (out / "points.ply").read_bytes()
    proc = _reconstruct(project, "results/own/reconstruction")
    assert proc.returncode == 2
    assert _error_lines(proc.stderr) == [
        "error: results/own/reconstruction: refusing to replace this folder: it holds 'notes.txt', which this "
        f"stage does not write (it writes {ENTRIES_TEXT}); move them away or choose another output folder"]
    assert (out / "notes.txt").read_text() == "the therapist's notes"
    assert (out / "points.ply").read_bytes() == points
    assert sorted(p.name for p in out.parent.iterdir()) == ["reconstruction"]      # no staging folder left


def test_the_dataset_generator_replaces_only_a_folder_holding_a_dataset(tmp_path):
    """`orthosis synthetic-arm --out` may point anywhere (data/synthetic_arm), so what it may
    replace is fixed by the contents: a folder with anything but a dataset is refused."""
    from pipeline.errors import InputError
    from pipeline.outdirs import staged_dir
    from reconstruction.synthetic.generate import DATASET_ENTRIES

    home = tmp_path / "home"
    (home / "Documents").mkdir(parents=True)
    (home / "Documents" / "diary.txt").write_text("private")
    with pytest.raises(InputError, match=r"home: refusing to replace this folder: it holds 'Documents', which this "
                                         r"stage does not write \(it writes README.md, arm_mesh.ply, "):
        with staged_dir(home, DATASET_ENTRIES, roots=None) as stage:
            (stage / "README.md").write_text("never swapped in")
    assert (home / "Documents" / "diary.txt").read_text() == "private"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home"]       # the staging folder is gone too
    dataset = tmp_path / "dataset"
    for text in ("first", "second"):                                   # a dataset replaces a dataset
        with staged_dir(dataset, DATASET_ENTRIES, roots=None) as stage:
            (stage / "README.md").write_text(text)
    assert (dataset / "README.md").read_text() == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dataset", "home"]


# -- item 3: staging folders of a killed reconstruction ----------------------------------------


def _dead_pid() -> int:
    """The id of a process that has finished (and been reaped)."""
    for _ in range(10):
        proc = subprocess.Popen(["true"])
        proc.wait()
        try:
            os.kill(proc.pid, 0)
        except ProcessLookupError:
            return proc.pid
    pytest.skip("could not find a process id that is not in use")


def test_a_later_run_removes_stale_staging_of_its_own_stage_only(project, tmp_path):
    host = re.sub(r"[^A-Za-z0-9._-]", "_", socket.gethostname())
    dead, live = _dead_pid(), os.getpid()          # this test's own process is alive throughout
    case_dir = project / "results" / "stale"
    stale = [f".reconstruction.tmp-{host}-{dead}",   # killed during the reconstruction
             f".reconstruction.old-{host}-{dead}",   # killed between the two renames
             f".reconstruction.tmp-{dead}"]          # named by earlier versions (no host)
    kept = [f".reconstruction.tmp-{host}-{live}",    # a run still in progress
            f".reconstruction.tmp-otherhost-{dead}",  # another machine's run (shared results/)
            f".sweep.tmp-{host}-{dead}",             # another output's staging
            ".reconstruction.tmp-notes"]             # not a staging name at all
    for name in stale + kept:
        (case_dir / name / "images").mkdir(parents=True)
        (case_dir / name / "images" / "img_000.jpg").write_bytes(b"a patient's photo")
    config = _config(tmp_path, "stale.yaml", "stale")
    proc = _snakemake(project, "--until", "reconstruct", "--configfile", config)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(p.name for p in case_dir.iterdir()) == sorted(kept + ["reconstruction"])
    assert all((case_dir / name / "images" / "img_000.jpg").is_file() for name in kept)
    log = (project / "logs" / "stale" / "reconstruct.log").read_text()
    for name in stale:
        assert f"removed the staging folder results/stale/{name} left by process {dead}, which is gone" in log


# -- item 4: the error line reaches the rule's log ---------------------------------------------


def _assert_error_in_log(proc: subprocess.CompletedProcess, log: Path, expected: str) -> None:
    """One ``error: `` line on stderr, containing ``expected``; the same line in the rule's log."""
    assert proc.returncode != 0
    lines = _error_lines(proc.stderr)
    assert len(lines) == 1 and expected in lines[0], proc.stderr[-3000:]
    assert any(line.endswith(f" ERROR orthosis.cli: {lines[0]}") for line in log.read_text().splitlines())
    assert f"Logfile {log.relative_to(log.parents[2]).as_posix()}: empty file" not in proc.stdout + proc.stderr


def test_the_cli_error_line_goes_to_stderr_once_and_to_the_log_file(project, tmp_path):
    log = tmp_path / "stage.log"
    proc = _run([*ORTHOSIS, "--log", str(log), "reconstruct", "--input", '{"scan": "missing.ply"}',
                 "--out", "results/cli/reconstruction"], project)
    line = ("error: input.scan: missing.ply: file not found; expected a PLY, OBJ or STL file")
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [line]
    assert log.read_text().splitlines()[-1].endswith(f" ERROR orthosis.cli: {line}")


def test_a_reconstruction_error_reaches_the_rules_log(project, tmp_path):
    # passes the schema (m is a unit), fails in the stage: the mesh is in mm, so 392 m across
    config = _config(tmp_path, "units.yaml", "units", input={"scan_units": "m"})
    proc = _snakemake(project, "--until", "reconstruct", "--configfile", config)
    _assert_error_in_log(proc, project / "logs" / "units" / "reconstruct.log", "error: input.scan_units: ")


def test_the_tray_refusal_reaches_the_fabrication_log(project, tmp_path):
    config = _config(tmp_path, "tray.yaml", "tray", fabrication={"printer": {"tray_mm": [100, 100, 50]}})
    proc = _snakemake(project, "results/tray/fabrication/orthosis.3mf", "--configfile", config)
    _assert_error_in_log(proc, project / "logs" / "tray" / "fabrication.log",
                         "does not fit the Stratasys Objet500 Connex tray 100 x 100 x 50 mm")
    assert not (project / "results" / "tray" / "fabrication" / "orthosis.3mf").exists()
