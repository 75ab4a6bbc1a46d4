"""The FE engine and the stiffness model's parts: CalculiX against closed-form answers, the mesh
of a sheet, the wedges' validity, the arm's load frame and the engine's one-line errors.

The whole stage on a real print runs in the workflow tests (tests/test_workflow.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from manifold3d import CrossSection, FillRule

from fabrication.stiffness.build import MIDSIDE_OF, corner_jacobians, straighten_midsides
from fabrication.stiffness.mesh import mesh_flat
from fabrication.stiffness.model import extrude, load_frame
from fabrication.vents import FE_SEGMENTS, circle, fe_outline, vent_cutouts
from mechanics.fe import ccx, verify
from mechanics.fe.materials import shore_a_to_young_mpa
from pipeline.errors import InputError

pytestmark = pytest.mark.skipif(not ccx.shutil.which("ccx"), reason="CalculiX (ccx) is installed by make setup")


# -- the engine against closed form (docs/stiffness.md, verification) ----------------------------

@pytest.mark.parametrize("case", verify.CASES, ids=lambda f: f.__name__)
def test_calculix_reproduces_the_closed_form_within_5_percent(case):
    r = case(threads=1)
    assert r["rel_error"] < 0.05, r
    assert r["fe"] > 0 and r["closed_form"] > 0


def test_the_hinge_strip_is_linear_in_its_moment():
    a = verify.hinge_strip_fold(moment_nmm=0.01)
    b = verify.hinge_strip_fold(moment_nmm=0.03)
    assert b["fe"] == pytest.approx(3.0 * a["fe"], rel=1e-6)


def test_shore_a_30_gives_about_1_2_mpa():
    # Ruess' relation lg E = 0.0235 S - 0.6403 (E in MPa)
    assert shore_a_to_young_mpa(30.0) == pytest.approx(10 ** (0.0235 * 30 - 0.6403), rel=1e-12)
    assert 1.0 < shore_a_to_young_mpa(30.0) < 1.3
    assert shore_a_to_young_mpa(60.0) > 4 * shore_a_to_young_mpa(30.0)


# -- errors ------------------------------------------------------------------------------------

def test_a_missing_engine_is_one_line_naming_the_variable(monkeypatch, tmp_path):
    monkeypatch.setenv(ccx.ENGINE_ENV, str(tmp_path / "no-ccx"))
    with pytest.raises(InputError) as info:
        ccx.require_engine("stiffness")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("stiffness: the FE engine CalculiX was not found")
    assert ccx.ENGINE_ENV in msg and "calculix-ccx" in msg


def test_a_broken_deck_is_one_line_from_the_engine():
    with pytest.raises(ccx.EngineError) as info:
        ccx.run("*NODE\n1,0,0,0\n*ELEMENT,TYPE=C3D8,ELSET=E\n1,1,2,3,4,5,6,7,8\n*STEP\n*STATIC\n*END STEP\n",
                what="broken deck")
    msg = str(info.value)
    assert "\n" not in msg and "broken deck" in msg


# -- the flat mesh ------------------------------------------------------------------------------

def _square(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _two_panels_and_a_vent():
    """Two 30 x 40 mm panels 3 mm apart on a 63 x 40 mm sheet with a Ø 8 mm vent in the left panel."""
    sheet = CrossSection([_square(0, 0, 63, 40)], FillRule.NonZero)
    panels = CrossSection([_square(0, 0, 30, 40), _square(33, 0, 63, 40)], FillRule.NonZero)
    vent, info = vent_cutouts([fe_outline({"face": 0, "centre_mm": [15.0, 20.0], "diameter_mm": 8.0})])
    return sheet - vent, panels - vent, info


def test_the_sheet_mesh_is_conforming_and_covers_the_sheet_exactly():
    sheet, panels, _ = _two_panels_and_a_vent()
    fm = mesh_flat(sheet, panels, crease_mm=1.0, panel_mm=8.0)
    corners = fm.xy[fm.tri[:, :3]]
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert np.all(area > 0), "every triangle counter-clockwise"
    assert area.sum() == pytest.approx(sheet.area(), rel=1e-9)
    assert area[fm.panel].sum() == pytest.approx(panels.area(), rel=1e-9)
    # conforming: an edge is shared by two triangles, or it lies on the sheet's outline or the vent
    edges = np.sort(np.concatenate([fm.tri[:, [0, 1]], fm.tri[:, [1, 2]], fm.tri[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    assert count.max() == 2
    boundary = uniq[count == 1]
    mid = fm.xy[boundary].mean(axis=1)
    on_outline = (np.abs(mid[:, 0]) < 1e-6) | (np.abs(mid[:, 0] - 63) < 1e-6) | (np.abs(mid[:, 1]) < 1e-6) | \
        (np.abs(mid[:, 1] - 40) < 1e-6)
    r = np.linalg.norm(mid - [15.0, 20.0], axis=1)
    on_vent = r < 4.0 / math.cos(math.pi / FE_SEGMENTS) + 1e-6
    assert np.all(on_outline | on_vent)
    # the crease strip is meshed at its size, the panels coarser
    crease_tri = corners[~fm.panel]
    assert np.all(crease_tri[:, :, 0].min(axis=1) >= 30 - 1e-9) and np.all(crease_tri[:, :, 0].max(axis=1) <= 33 + 1e-9)
    assert (~fm.panel).sum() >= 2 * 40 / 1.0 * 0.8


def test_the_fe_vent_contains_the_printed_one():
    hole = {"face": 3, "centre_mm": [1.0, 2.0], "diameter_mm": 10.0}
    printed = CrossSection([circle(hole["centre_mm"], hole["diameter_mm"])], FillRule.NonZero)
    fe, _ = vent_cutouts([fe_outline(hole)])
    assert (printed - fe).area() < 1e-6 * printed.area()
    assert fe.area() > printed.area()


def test_extruded_wedges_are_valid_and_straightened_midsides_sit_mid_edge():
    sheet, panels, _ = _two_panels_and_a_vent()
    fm = mesh_flat(sheet, panels, crease_mm=2.0, panel_mm=10.0)
    flat, node2d, blocks = extrude(fm, [(0.0, 1.0, True, True), (1.0, 3.0, True, False)])
    wedges = np.concatenate([b[1] for b in blocks])
    assert np.all(corner_jacobians(flat[wedges[:, :6]]) > 0)
    mirrored = flat * [1.0, 1.0, -1.0]
    assert np.all(corner_jacobians(mirrored[wedges[:, :6]]) < 0)
    bent = flat + 0.3 * np.sin(flat[:, [0]] / 7.0) * [0.0, 0.0, 1.0] + 0.2 * np.cos(flat[:, [1]] / 5.0) * [1, 0, 0]
    straight = straighten_midsides(bent, wedges)
    for m, a, b in MIDSIDE_OF:
        np.testing.assert_allclose(straight[wedges[:, m]], 0.5 * (bent[wedges[:, a]] + bent[wedges[:, b]]), atol=1e-12)
    corners = np.unique(wedges[:, :6])
    np.testing.assert_array_equal(straight[corners], bent[corners])


# -- the arm's load frame -------------------------------------------------------------------------

def _ellipses(theta):
    return [{"center_mm": [0.0, 0.0, z], "theta_rad": theta} for z in (0.0, 100.0, 200.0)]


@pytest.mark.parametrize("theta", [0.0, 0.7, 2.0])
def test_the_load_frame_is_orthonormal_and_points_at_the_thumb(theta):
    thumb = np.array([30.0 * math.cos(theta + 0.3), 30.0 * math.sin(theta + 0.3), 190.0])
    f = load_frame(_ellipses(theta), thumb, "right")
    m = np.stack([f.long, f.radial, f.dorsal])
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(f.long, [0, 0, 1], atol=1e-12)
    assert float((thumb - [0, 0, 200.0]) @ f.radial) > 0
    # the opposite thumb side flips the radial axis
    g = load_frame(_ellipses(theta), -thumb * [1, 1, 0] + [0, 0, 190.0], "right")
    np.testing.assert_allclose(g.radial, -f.radial, atol=1e-12)


def test_left_and_right_hands_flex_about_opposite_axes():
    thumb = np.array([30.0, 0.0, 190.0])
    right, left = load_frame(_ellipses(0.0), thumb, "right"), load_frame(_ellipses(0.0), thumb, "left")
    np.testing.assert_allclose(right.moment_axis("flexion"), -left.moment_axis("flexion"), atol=1e-12)
    np.testing.assert_allclose(right.moment_axis("radial"), left.moment_axis("radial"), atol=1e-12)
    for f in (right, left):
        for a, b in (("flexion", "extension"), ("radial", "ulnar"), ("pronation", "supination")):
            np.testing.assert_allclose(f.moment_axis(a), -f.moment_axis(b), atol=1e-12)
        # flexion turns the hand towards the palm: the hand end (along +long) moves palmar (-dorsal)
        assert float(np.cross(f.moment_axis("flexion"), f.long) @ f.dorsal) < 0


# -- one crease's cross-section, folded (large deformation, neo-Hookean Agilus30) ----------------

def test_a_folded_crease_section_converges_and_strains_more_the_further_it_folds():
    from mechanics.fe.crease_section import crease_section_fe

    small = crease_section_fe(-10.0, 3.0, 3.0, 3.0, 1.0, mesh_mm=0.25, threads=1)
    large = crease_section_fe(-20.0, 3.0, 3.0, 3.0, 1.0, mesh_mm=0.25, threads=1)
    for r in (small, large):
        assert r["converged"], r.get("error")
        # averaged over 0.25 mm the membrane strains less than the arc model's h psi / w, its corner
        # peak more: the arc model is a mean, not the peak (docs/stiffness.md)
        assert 0.3 * r["arc_strain"] < r["checked_tension"] < r["arc_strain"]
        assert r["tension"]["corner"] > r["checked_tension"]
        assert r["peel_mpa"] > 0
    assert 1.6 < large["checked_tension"] / small["checked_tension"] < 2.4


# -- fold stops: their geometry and their contact ------------------------------------------------

def test_a_beam_landing_on_stops_carries_the_rest_of_the_load_on_them():
    """The contact solver (mechanics/fe/contact.py) on the closed form: a cantilever whose tip
    lands on stops after half its free deflection stops there, and the stops carry the rest."""
    r = verify.cantilever_on_stop(clearance_share=0.5)
    assert r["rel_error"] < 0.05 and r["active"] == 5
    assert r["tip_deflection_mm"] == pytest.approx(r["clearance_mm"], rel=1e-6)


def test_stops_release_when_the_load_pulls_away_or_never_reach():
    free = verify.cantilever_strip()["fe"]
    up = verify.cantilever_on_stop(force_n=-1.0)
    assert up["fe"] == 0.0 and up["active"] == 0
    assert -up["tip_deflection_mm"] == pytest.approx(free, rel=1e-3)
    far = verify.cantilever_on_stop(clearance_share=1.2)
    assert far["fe"] == 0.0 and far["active"] == 0
    assert far["tip_deflection_mm"] == pytest.approx(free, rel=1e-3)


@pytest.fixture(scope="module")
def bevelled_tube(tmp_path_factory):
    """A 6 mm sheet on a Yoshimura tube (tests/fold_fixtures.py): its valleys need bevelled walls
    (2 t tan(psi / 2) + 0.2 mm at the top exceeds the width the strain asks for), cut so that the
    top corners meet with 0.2 mm to spare at the design angle."""
    import json

    from design.fold_file import read_fold
    from fabrication.stage import FabricationOptions, prepare_print
    from fold_fixtures import yoshimura_fold
    from pipeline.config import section_defaults

    path = tmp_path_factory.mktemp("tube") / "tube.fold"
    path.write_text(json.dumps(yoshimura_fold()))
    pattern = read_fold(path)
    fab = {**section_defaults("fabrication"), "hinge": "membrane", "thickness_mm": 6.0, "crease_width_mm": 0.5}
    prep = prepare_print(pattern, None, None, FabricationOptions.from_dict(fab))
    st = {**section_defaults("stiffness"), "mesh": {"crease_mm": 3.0, "panel_mm": 16.0}}
    frame = load_frame([{"center_mm": [0, 0, 30.0], "theta_rad": 0.0}, {"center_mm": [0, 0, 140.0], "theta_rad": 0.0}],
                       None, "right")
    return pattern, prep, st, frame


def test_fold_stop_gaps_open_by_the_printed_clearance_at_the_design_angle(bevelled_tube):
    """The contact pairs across the bevelled valleys must start with the printed clearance: a
    corner placed on the wrong side of its wall (a sign slip once made them start 2 mm apart,
    through each other) shows here."""
    from fabrication.stiffness.build import build
    from mechanics.hinges.base import CONTACT_CLEARANCE_MM

    pattern, prep, st, frame = bevelled_tube
    assert prep.emb.checks["bevelled_creases"] == int((pattern.fold_angle_deg > 0).sum()) > 0
    built = build(prep, st, frame.long, True)
    clearance = np.array([c for *_, c in built.stops])
    assert len(clearance) > 100
    # most pairs sit mid-crease, where the pose is the design's: the printed clearance, within the
    # pattern's own misfit (a few tenths of a millimetre)
    assert np.median(clearance) == pytest.approx(CONTACT_CLEARANCE_MM, abs=0.1)
    assert np.percentile(clearance, 10) > 0.0


def test_a_print_with_fold_stops_is_stiffer_than_the_same_print_without(bevelled_tube):
    """Both computed on CalculiX, the same mesh: under the 2 N·m flexion moment the bevelled
    valleys on the compressed side close their 0.2 mm and bear, so the print turns less; under
    the hand's weight none has closed yet, and the rotation is the linear model's share."""
    from fabrication.stiffness.build import build
    from fabrication.stiffness.model import assemble, solve_cases
    from mechanics.fe.materials import AGILUS_POISSON, VERO_POISSON, Elastic

    pattern, prep, st, frame = bevelled_tube
    rigid = Elastic("VERO", 2000.0, VERO_POISSON, "test")
    soft = Elastic("AGILUS", shore_a_to_young_mpa(30.0), AGILUS_POISSON, "test")
    rot = {}
    for stops in (False, True):
        built = build(prep, st, frame.long, stops)
        asm = assemble(built.model, rigid, soft, built.held, built.hand, built.ties, built.stops, built.fasteners)
        assert asm.unilateral == stops
        raw = solve_cases(asm, frame, {"flexion": 2.0}, 0.3 if stops else None, 1, 600.0, cases=("flexion",))
        rot[stops] = raw["flexion"]
    free, held = rot[False]["rotation_rad"][-1], rot[True]["rotation_rad"]
    assert rot[True]["moment_nm"] == [0.3, 2.0]
    assert held[0] == pytest.approx(0.15 * free, rel=1e-4)        # nothing bears yet
    assert rot[True]["stops_bearing"] > 0 and rot[True]["stop_force_total_n"] > 0
    assert held[-1] < 0.85 * free                                   # measured: 2.57° against 3.79°


def test_the_tied_nodes_carry_exactly_the_load_through_the_fastener():
    """The stiffness stage reads each fastener's force as the summed nodal forces of its tied
    nodes: on a lap joint all of the applied force passes there, and nothing else does."""
    r = verify.lap_joint_force(force_n=10.0)
    assert r["fe"] == pytest.approx(10.0, rel=1e-6) and r["off_axis_n"] < 1e-6
