"""The design stage end to end (design.stage, `orthosis design`), its input checks, and the bundled arm."""

from __future__ import annotations

import json

import numpy as np
import pytest

from design.ellipse_set import EllipseSet, demo_forearm
from design.stage import StageOptions, run_design
from design.tolerances import FLAT_STRAIN_BUDGET
from orthosis.cli import main as orthosis
from pipeline.errors import InputError

CONFIG = {"select": "manual", "heights_mm": [30, 65, 105, 140, 190, 220, 250], "polygon_degree": 5,
          "weights": [10, 1], "tol_length_mm": 20, "tol_developability_deg": 1}


@pytest.fixture(scope="module")
def ellipses_json(tmp_path_factory):
    path = tmp_path_factory.mktemp("case") / "ellipses.json"
    path.write_text(json.dumps({"ellipses": demo_forearm().to_records(), "rejected": []}))
    return path


@pytest.fixture(scope="module")
def stage_run(ellipses_json, tmp_path_factory):
    out = tmp_path_factory.mktemp("design")
    assert orthosis(["design", "--ellipses", str(ellipses_json), "--out-dir", str(out),
                     "--options", json.dumps(CONFIG)]) == 0
    return out


def test_stage_outputs(stage_run):
    for name in ("design.json", "folded.ply", "crease_pattern.svg", "crease_pattern.fold", "design.png"):
        assert (stage_run / name).is_file(), name
    d = json.loads((stage_run / "design.json").read_text())
    assert d["parameters"]["heights_mm"] == CONFIG["heights_mm"] and d["parameters"]["polygon_degree"] == 5
    assert np.array(d["phi_rad"]).shape == (7, 5) and np.array(d["vertices_mm"]).shape == (7, 5, 3)
    m = d["metrics"]
    for key in ("mean_length_violation_mm", "max_length_violation_mm", "mean_developability_violation_deg",
                "max_developability_violation_deg", "area_excess_mm2", "converged",
                "flat_max_edge_strain", "within_paper_filter", "n_fold_sign_mismatch",
                "n_assignment_disagreements"):
        assert key in m
    assert m["n_assignment_disagreements"] == 0
    assert "runtime_s" not in m                  # run times go to the log, not the artefact
    assert m["within_paper_filter"] and m["flat_max_edge_strain"] <= FLAT_STRAIN_BUDGET + 1e-6
    ply = (stage_run / "folded.ply").read_bytes()
    assert ply.startswith(b"ply\nformat binary_little_endian 1.0\n")
    assert b"element vertex 35\n" in ply and b"element face 60\n" in ply
    import trimesh

    mesh = trimesh.load(stage_run / "folded.ply", process=False)
    assert np.allclose(mesh.vertices, np.array(d["vertices_mm"]).reshape(-1, 3), atol=1e-4)


def test_stage_is_deterministic(stage_run, ellipses_json, tmp_path):
    run_design(ellipses_json, tmp_path, CONFIG, figure=False)
    for name in ("folded.ply", "crease_pattern.svg", "crease_pattern.fold"):
        assert (tmp_path / name).read_bytes() == (stage_run / name).read_bytes(), name


@pytest.mark.parametrize("change,message", [
    ({"heights_mm": [30, 137, 250]},
     "design.heights_mm: 137 is not a height of E (ellipses.json has 30..250 every 5 mm)"),
    ({"heights_mm": [30, 250, 140]}, "design.heights_mm: [30, 250, 140] is not strictly increasing"),
    ({"heights_mm": [30]}, "design.heights_mm: [30] has 1 values; expected at least 2 values"),
    ({"heights_mm": list(range(30, 255, 5)) + [255]}, "46 cuts requested but"),
    ({"polygon_degree": 2}, "design.polygon_degree: 2 is not accepted"),
    ({"weights": [1, 2, 3]}, "design.weights: [1, 2, 3] has 3 values"),
    ({"weights": [1]}, "design.weights: [1] has 1 values"),
    ({"tol_length_mm": 0}, "design.tol_length_mm: 0 is not accepted; expected a value > 0"),
    ({"tol_developability_deg": -1}, "design.tol_developability_deg: -1 is not accepted"),
    ({"select": "best"}, "design.select: 'best' is not accepted"),
    ({"select": "auto"}, "needs the sweep's selected.json"),
    ({"zeta": 7}, "design.zeta: unknown key 'zeta'"),
])
def test_bad_input_is_one_clear_error_before_any_work(ellipses_json, tmp_path, change, message):
    out = tmp_path / "out"
    with pytest.raises(InputError) as exc:
        run_design(ellipses_json, out, {**CONFIG, **change})
    assert message in str(exc.value).replace(str(ellipses_json), "ellipses.json")
    assert not out.exists()                     # nothing written


def test_cli_reports_bad_input(ellipses_json, tmp_path, capsys):
    code = orthosis(["design", "--ellipses", str(ellipses_json), "--out-dir", str(tmp_path),
                     "--options", json.dumps({**CONFIG, "heights_mm": [30, 137]})])
    assert code == 2
    assert "error: design.heights_mm: 137 is not a height of E" in capsys.readouterr().err
    assert orthosis(["design", "--ellipses", str(ellipses_json), "--out-dir", str(tmp_path), "--options", "{"]) == 2


def test_select_auto_reads_the_winner(ellipses_json, tmp_path):
    sel = tmp_path / "selected.json"
    sel.write_text(json.dumps({"winner": {"heights_mm": [30, 90, 160, 250], "polygon_degree": 6,
                                          "weights": [1, 1], "score": 0.1}}))
    d = run_design(ellipses_json, tmp_path / "out", {**CONFIG, "select": "auto"}, selected_json=sel, figure=False)
    assert d["parameters"]["heights_mm"] == [30, 90, 160, 250] and d["parameters"]["polygon_degree"] == 6
    assert d["parameters"]["weights"] == [1.0, 1.0] and d["parameters"]["select"] == "auto"
    sel.write_text(json.dumps({"winner": None, "runners_up": []}))
    with pytest.raises(InputError, match="selected no design"):
        run_design(ellipses_json, tmp_path / "out2", {**CONFIG, "select": "auto"}, selected_json=sel)


def test_the_winners_solution_is_built_again_without_optimising(ellipses_json, stage_run, tmp_path, monkeypatch):
    """selected.json carries the build the sweep's realised check accepted; the design stage develops it
    again without running the optimiser, to the same FOLD file and design as optimising it."""
    import design.optimize
    from design.fit import Arm, fit_design, solution_record
    from design.stage import StageOptions

    opts = StageOptions.from_dict(CONFIG)
    E = EllipseSet.from_json(ellipses_json)
    S = E.take([int(np.argmin(np.abs(E.heights_mm - h))) for h in CONFIG["heights_mm"]])
    from design.fit import FitOptions

    record = solution_record(fit_design(S, opts.design_options(), Arm.from_stack(E), FitOptions()))
    sel = tmp_path / "selected.json"
    sel.write_text(json.dumps({"winner": {"heights_mm": CONFIG["heights_mm"], "polygon_degree": 5,
                                          "weights": [10, 1], "score": 0.1, "solution": record}}))

    def no_optimiser(*args, **kwargs):
        raise AssertionError("the design stage optimised a design selected.json carries")

    monkeypatch.setattr(design.optimize, "optimize_design", no_optimiser)
    out = tmp_path / "auto"
    run_design(ellipses_json, out, {**CONFIG, "select": "auto"}, selected_json=sel, figure=False)
    assert (out / "crease_pattern.fold").read_bytes() == (stage_run / "crease_pattern.fold").read_bytes()
    auto, manual = (json.loads((d / "design.json").read_text()) for d in (out, stage_run))
    for key in ("phi_rad", "vertices_mm", "metrics", "fit"):
        assert auto[key] == manual[key], key
    record["phi_rad"] = "not a list"
    sel.write_text(json.dumps({"winner": {"heights_mm": CONFIG["heights_mm"], "polygon_degree": 5,
                                          "weights": [10, 1], "score": 0.1, "solution": record}}))
    with pytest.raises(InputError, match="solution in selected.json is malformed"):
        run_design(ellipses_json, tmp_path / "bad", {**CONFIG, "select": "auto"}, selected_json=sel, figure=False)


def test_options_dataclass_defaults_match_the_config_schema():
    import yaml

    from pipeline.config import SCHEMA_PATH

    props = yaml.safe_load(SCHEMA_PATH.read_text())["properties"]["design"]["properties"]
    defaults = StageOptions()
    for key, spec in props.items():
        if "default" in spec:
            value = getattr(defaults, key)
            assert (list(value) if isinstance(value, tuple) else value) == spec["default"], key


def test_bundled_ground_truth(ground_truth, tmp_path):
    """The synthetic arm's exact ellipses: the default design, flat pattern a development of the folded form."""
    E = EllipseSet.from_records(ground_truth["ellipses"], source="ground_truth.json")
    path = tmp_path / "ellipses.json"
    path.write_text(json.dumps({"ellipses": E.to_records()}))
    d = run_design(path, tmp_path / "design", CONFIG, figure=False)
    m = d["metrics"]
    assert m["converged"] and m["mean_length_violation_mm"] <= 0.5
    assert m["within_paper_filter"]
    fold = json.loads((tmp_path / "design" / "crease_pattern.fold").read_text())
    flat, folded = np.array(fold["vertices_coords"]), np.array(fold["file_frames"][0]["vertices_coords"])
    e = np.array(fold["edges_vertices"])
    strain = np.abs(np.linalg.norm(flat[e[:, 0]] - flat[e[:, 1]], axis=1)
                    / np.linalg.norm(folded[e[:, 0]] - folded[e[:, 1]], axis=1) - 1)
    assert strain.max() == pytest.approx(m["flat_max_edge_strain"], abs=1e-6)
    # the contract (docs/CONTRACTS.md, FOLD file): the file's flat and folded edges agree within the
    # strain budget, because its folded form is the realised one (design/realise.py)
    assert FLAT_STRAIN_BUDGET == 0.005
    assert strain.max() <= FLAT_STRAIN_BUDGET + 1e-6, f"worst edge strain {100 * strain.max():.3f} %"
    # a paper test fold from the SVG works: every crease is assigned the sense its folded form folds it
    # in, also where the optimised form is concave and folds against the Yoshimura pattern
    assert m["n_assignment_disagreements"] == 0 and m["n_fold_sign_mismatch"] > 0
    asg, angle = np.array(fold["edges_assignment"]), np.array(fold["edges_foldAngle"])
    assert np.all(angle[asg == "V"] > 0) and np.all(angle[asg == "M"] < 0)
