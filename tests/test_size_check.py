"""The anthropometric size check of the ellipse stage (reconstruction/anthropometry.py).

A wrongly sized board (or a scan in the wrong unit) scales the whole cloud and no residual
shows it; the ellipse stage compares the arm's circumferences with human ranges instead.
Ground truth: circles and cones of known circumference fitted by the real stage, and the
bundled arm's mesh (wrist 158.7 mm, forearm 247.8 mm) as a scan, as it is and scaled by 0.75
about the board origin (as from a board printed with 30 mm squares but configured as 40 mm), run through Snakemake.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from conftest import DATA, REPO, env_with_venv
from pipeline.errors import InputError
from reconstruction import anthropometry as anth
from reconstruction.ellipses import EllipseOptions

BOARD = {"dictionary": "DICT_5X5_100", "squares_x": 7, "squares_y": 5, "square_mm": 30, "marker_mm": 22.5}


def circles(circumferences_mm, heights_mm=None):
    """Ellipse records of circles with the given circumferences (mm)."""
    c = np.asarray(circumferences_mm, dtype=float)
    h = np.arange(len(c)) * 10.0 + 30.0 if heights_mm is None else np.asarray(heights_mm, dtype=float)
    return [{"height_mm": float(hh), "a_mm": cc / (2 * math.pi), "b_mm": cc / (2 * math.pi)} for hh, cc in zip(h, c)]


# ---------------------------------------------------------------- circumference and bounds
def test_circumference_is_exact_for_circles_and_a_known_ellipse():
    r = np.array([1.0, 19.1, 40.0, 71.6])
    assert np.allclose(anth.ellipse_circumference_mm(r, r), 2 * np.pi * r, rtol=1e-15, atol=0)
    # a = 2, b = 1: 8 E(sqrt(3)/2) = 9.688448220547675... (complete elliptic integral of the second kind)
    assert anth.ellipse_circumference_mm(2.0, 1.0) == pytest.approx(9.688448220547675, rel=1e-9)
    assert anth.ellipse_circumference_mm(3.0, 1.0) == pytest.approx(13.364893220555258, rel=5e-8)


@pytest.mark.parametrize("group,smallest,largest,passed", [
    ("adult", 120.1, 449.9, True), ("adult", 119.9, 300.0, False), ("adult", 150.0, 450.1, False),
    ("child", 75.1, 449.9, True), ("child", 74.9, 200.0, False), ("child", 119.0, 185.8, True),
    ("off", 10.0, 5000.0, None),
])
def test_bounds_with_circles_of_known_circumference(group, smallest, largest, passed):
    check = anth.size_check(circles([largest, 0.5 * (smallest + largest), smallest]), group)
    assert check["passed"] is passed
    assert check["smallest"] == {"height_mm": 50.0, "circumference_mm": smallest}
    assert check["largest"] == {"height_mm": 30.0, "circumference_mm": largest}
    assert check["accepted_mm"] == (None if group == "off" else [anth.SMALLEST_MIN_MM[group], anth.LARGEST_MAX_MM])


def test_bounds_are_the_documented_values():
    assert anth.SMALLEST_MIN_MM == {"adult": 120.0, "child": 75.0} and anth.LARGEST_MAX_MM == 450.0
    assert EllipseOptions().size_check == "adult" == anth.DEFAULT_GROUP
    schema = yaml.safe_load((REPO / "workflow/schemas/config.schema.yaml").read_text())
    key = schema["properties"]["ellipses"]["properties"]["size_check"]
    assert key["default"] == "adult" and key["enum"] == list(anth.GROUPS)


def test_refusal_message_names_values_range_and_what_to_measure():
    source = anth.parse_scale_source({"kind": "board", "board": BOARD})
    with pytest.raises(InputError) as err:
        anth.check_arm_size(circles([185.8, 119.0], [45, 150]), "adult", source, "results/c/cropped.ply")
    assert str(err.value) == (
        "results/c/cropped.ply: the arm is too small for a human forearm, so the cloud's scale is probably wrong "
        "(smallest circumference 119.0 mm at H = 150 mm, largest 185.8 mm at H = 45 mm; accepted for "
        "ellipses.size_check: adult 120 to 450 mm, from ANSUR II and paediatric data); measure the printed "
        "board's 100 mm bar and its squares with a ruler: if they differ from the config, set board.square_mm "
        "and board.marker_mm (now 30 and 22.5 mm) to the printed sizes (or reprint the board at 100 %); if the "
        "board is right and the arm really is this small (a child or a very small adult), set "
        "ellipses.size_check: child; ellipses.json was not written")
    with pytest.raises(InputError, match=r"too large .* largest 2540\.0 mm .* check input\.scan_units \(now mm\)"):
        anth.check_arm_size(circles([2540.0, 400.0]), "child", {"kind": "scan", "scan_units": "mm"}, "c.ply")


@pytest.mark.parametrize("bad,match", [
    ({"kind": "tape"}, r"--scale-source\.kind: 'tape'"),
    ({"kind": "scan", "scan_units": "cm"}, r"input\.scan_units: 'cm'"),
    ({"kind": "board", "board": {**BOARD, "marker_mm": 40}}, r"board\.marker_mm"),
    ({"kind": "board", "board": BOARD, "units": "mm"}, r"--scale-source\.units: unknown key"),
])
def test_bad_scale_source_and_group_raise_input_error(bad, match):
    with pytest.raises(InputError, match=match):
        anth.parse_scale_source(bad)
    with pytest.raises(InputError, match=r"ellipses\.size_check: 'kids' is not accepted; expected one of adult, child, off"):
        EllipseOptions.from_dict({"size_check": "kids"})


# ---------------------------------------------------------------- the stage's command line
def cone_cloud(r30_mm, r250_mm, n=40_000, seed=5):
    """(n, 3) points on a cone over z = 20..260 mm whose radius is r30_mm at z = 30 and r250_mm at z = 250."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(20.0, 260.0, n)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    r = r30_mm + (r250_mm - r30_mm) * (z - 30.0) / 220.0
    return np.column_stack((r * np.cos(phi), r * np.sin(phi), z))


def _run_cli(tmp_path, cloud, group, source):
    from orthosis.cli import main
    from pipeline.io import write_points_ply

    path = tmp_path / "cropped.ply"
    write_points_ply(path, cloud)
    out = tmp_path / "ellipses.json"
    rc = main(["ellipses", "--cloud", str(path), "--out", str(out), "--options",
               json.dumps({"from_mm": 30, "to_mm": 250, "step_mm": 10, "size_check": group}),
               "--scale-source", json.dumps(source)])
    return rc, out


def test_cli_records_the_circumferences_of_a_cone(tmp_path):
    r30, r250 = 40.0, 22.0                       # 251.3 mm at H = 30 down to 138.2 mm at H = 250
    rc, out = _run_cli(tmp_path, cone_cloud(r30, r250), "adult", {"kind": "board", "board": BOARD})
    assert rc == 0
    doc = json.loads(out.read_text())
    sc = doc["size_check"]
    assert sc["passed"] is True and sc["group"] == "adult" and sc["accepted_mm"] == [120.0, 450.0]
    assert sc["scale_source"] == {"kind": "board", "board": {**BOARD, "square_mm": 30.0, "marker_mm": 22.5}}
    assert sc["smallest"]["height_mm"] == 250 and sc["largest"]["height_mm"] == 30
    assert sc["smallest"]["circumference_mm"] == pytest.approx(2 * math.pi * r250, abs=0.15)
    assert sc["largest"]["circumference_mm"] == pytest.approx(2 * math.pi * r30, abs=0.15)
    for e in doc["ellipses"]:
        assert e["circumference_mm"] == pytest.approx(float(anth.ellipse_circumference_mm(e["a_mm"], e["b_mm"])))


def test_cli_refuses_a_too_small_cylinder_and_writes_nothing(tmp_path, capsys):
    r = 118.0 / (2 * math.pi)                    # a 118 mm "wrist": below the adult range, inside the child range
    rc, out = _run_cli(tmp_path, cone_cloud(r, r), "adult", {"kind": "scan", "scan_units": "mm"})
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert "the arm is too small for a human forearm" in err and "smallest circumference 118.0 mm" in err
    assert "accepted for ellipses.size_check: adult 120 to 450 mm" in err and "check input.scan_units (now mm)" in err
    rc, out = _run_cli(tmp_path, cone_cloud(r, r), "child", {"kind": "scan", "scan_units": "mm"})
    assert rc == 0 and json.loads(out.read_text())["size_check"]["passed"] is True
    rc, out = _run_cli(tmp_path, cone_cloud(5.0, 5.0), "off", {})
    sc = json.loads(out.read_text())["size_check"]
    assert rc == 0 and sc["passed"] is None and sc["accepted_mm"] is None and sc["scale_source"] is None


# ---------------------------------------------------------------- report and ticket
def test_report_block_and_ticket_open_with_the_scale(tmp_path):
    from docutils.core import publish_parts

    from fabrication.stage import run_fabrication
    from pipeline.io import write_json
    from reconstruction.size_report import size_check_rst
    from test_fabrication_fixtures import CROP_NO_THUMB, write_inputs

    check = anth.size_check(circles([247.8, 158.7], [60, 205]), "adult",
                            anth.parse_scale_source({"kind": "board", "board": {**BOARD, "square_mm": 40,
                                                                                 "marker_mm": 30}}))
    html = publish_parts(size_check_rst(check), writer="html",
                         settings_overrides={"report_level": 1, "halt_level": 2})["body"]
    assert "DICT_5X5_100, 7 x 5 squares of 40 mm with 30 mm markers" in html and "100 mm bar" in html
    assert "158.7 mm at H = 205 mm" in html and "247.8 mm at H = 60 mm" in html

    inputs = write_inputs(tmp_path / "in")
    write_json(tmp_path / "ellipses.json", {"ellipses": [], "size_check": check})
    ticket = run_fabrication(inputs["fold"], inputs["design"], None, tmp_path / "out", {"render": False},
                             crop=CROP_NO_THUMB, ellipses_json=tmp_path / "ellipses.json")
    assert list(ticket)[0] == "size_check" and ticket["size_check"] == check
    md = (tmp_path / "out" / "ticket.md").read_text()
    sections = [line for line in md.splitlines() if line.startswith("## ")]
    assert sections[0] == "## Check the scale before printing"
    assert "squares of 40 mm with 30 mm markers" in md and "158.7 mm at H = 205 mm" in md

    write_json(tmp_path / "bad.json", {"ellipses": [], "size_check": {**check, "passed": False}})
    with pytest.raises(InputError, match=r"bad\.json: the arm failed the size check"):
        run_fabrication(inputs["fold"], inputs["design"], None, tmp_path / "out2", {"render": False},
                        crop=CROP_NO_THUMB, ellipses_json=tmp_path / "bad.json")
    assert not (tmp_path / "out2" / "orthosis.3mf").exists()


# ---------------------------------------------------------------- Snakemake on a scaled scan
def _scan_case(workdir, name, scale):
    """A config whose input is the bundled arm mesh scaled by ``scale`` about the board origin."""
    import trimesh

    mesh = trimesh.load(DATA / "arm_mesh.ply", process=False)
    mesh.vertices = np.asarray(mesh.vertices) * scale
    scan = workdir / f"arm_x{scale:g}.ply"
    mesh.export(scan)
    cfg = yaml.safe_load((REPO / "configs" / "config.yaml").read_text())
    cfg["case"] = name
    cfg["input"] = {"photos": None, "scan": str(scan), "scan_units": "mm", "align": "keep"}
    path = workdir / f"{name}.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


@pytest.mark.slow
@pytest.mark.skipif(not (DATA / "arm_mesh.ply").is_file(), reason="bundled dataset missing (make dataset)")
def test_snakemake_stops_a_scan_at_three_quarter_scale_and_passes_it_at_full_scale(tmp_path):
    def snakemake(config, name):
        return subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
                               "--cores", "2", "--configfile", str(config), "--directory", str(tmp_path),
                               f"results/{name}/ellipses.json"],
                              cwd=REPO, capture_output=True, text=True, env=env_with_venv(), timeout=600)

    small = snakemake(_scan_case(tmp_path, "arm075", 0.75), "arm075")
    text = small.stdout + small.stderr
    assert small.returncode != 0, text[-3000:]
    assert "results/arm075/cropped.ply: the arm is too small for a human forearm" in text, text[-3000:]
    assert "smallest circumference 119.0 mm at H = 150 mm" in text      # 0.75 x 158.7 mm at 0.75 x 200 mm
    assert "check input.scan_units (now mm)" in text and "ellipses.json was not written" in text
    assert (tmp_path / "results/arm075/cropped.ply").is_file()
    assert not (tmp_path / "results/arm075/ellipses.json").exists()

    full = snakemake(_scan_case(tmp_path, "arm1", 1.0), "arm1")
    assert full.returncode == 0, (full.stdout + full.stderr)[-3000:]
    sc = json.loads((tmp_path / "results/arm1/ellipses.json").read_text())["size_check"]
    assert sc["passed"] is True and sc["scale_source"] == {"kind": "scan", "scan_units": "mm"}
    assert sc["smallest"] == {"height_mm": 205.0, "circumference_mm": 158.7}
    assert sc["largest"] == {"height_mm": 60.0, "circumference_mm": 247.8}
