"""The fabrication stage end to end: 3MF (lib3mf strict and an independent reader), STLs,
ticket, placement, determinism, tray refusal, patient label, CLI."""

from __future__ import annotations

import json
import locale
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from fabrication.stage import run_fabrication
from fabrication.threemf import METADATA_NAMESPACE
from pipeline.errors import InputError
from test_fabrication_fixtures import CROP, CROP_NO_THUMB, thumb_cloud, write_inputs

CORE = "{http://schemas.microsoft.com/3dmanufacturing/core/2015/02}"
PROD = "{http://schemas.microsoft.com/3dmanufacturing/production/2015/06}"
TRAY = (490.0, 390.0, 200.0)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return write_inputs(tmp_path_factory.mktemp("fab_in"), cloud=thumb_cloud())


@pytest.fixture(scope="module")
def run_a(inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("fab_a")
    ticket = run_fabrication(inputs["fold"], inputs["design"], inputs["points"], out, {}, crop=CROP)
    return out, ticket


@pytest.fixture(scope="module")
def run_b(inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("fab_b")
    ticket = run_fabrication(inputs["fold"], inputs["design"], inputs["points"], out, {"render": False}, crop=CROP)
    return out, ticket


def _model(path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("3D/3dmodel.model"))


def test_outputs_written(run_a):
    out, ticket = run_a
    for name in ("orthosis.3mf", "ticket.json", "ticket.md", "panels_VeroWhitePlus.stl",
                 "creases_Agilus30Black.stl", "render.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert (out / "render.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # timings reach the caller, never the print handoff (bench/bench_fabrication.py times the stage)
    assert set(ticket["timings_s"]) == {"to_3mf_s", "folded_solid_s", "total_s"}
    assert (out / "folded_on_arm.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "timings_s" not in json.loads((out / "ticket.json").read_text())
    assert "runtime" not in (out / "ticket.md").read_text()


def test_lib3mf_strict_read_back(run_a):
    import lib3mf

    out, ticket = run_a
    wrapper = lib3mf.get_wrapper()
    model = wrapper.CreateModel()
    reader = model.QueryReader("3mf")
    reader.SetStrictModeActive(True)
    reader.ReadFromFile(str(out / "orthosis.3mf"))
    assert reader.GetWarningCount() == 0
    assert model.GetUnit() == lib3mf.ModelUnit.MilliMeter
    meshes = model.GetMeshObjects()
    names = {}
    while meshes.MoveNext():
        m = meshes.GetCurrentMeshObject()
        assert m.IsManifoldAndOriented()
        res, pid, has = m.GetObjectLevelProperty()
        names[m.GetName()] = pid
    assert names == {"panels (VeroWhitePlus)": 1, "creases (Agilus30Black)": 2}
    assert ticket["readback"]["warnings"] == 0


def test_independent_reader_xml_and_trimesh(run_a):
    import trimesh

    out, ticket = run_a
    root = _model(out / "orthosis.3mf")
    assert root.get("unit") == "millimeter"
    groups = root.findall(f"{CORE}resources/{CORE}basematerials")
    assert len(groups) == 1
    bases = [(b.get("name"), b.get("displaycolor")) for b in groups[0].findall(f"{CORE}base")]
    assert bases == [("VeroWhitePlus", "#F0F0EBFF"), ("Agilus30Black", "#2D2D2DFF")]
    objects = root.findall(f"{CORE}resources/{CORE}object")
    meshes = [o for o in objects if o.find(f"{CORE}mesh") is not None]
    assemblies = [o for o in objects if o.find(f"{CORE}components") is not None]
    assert len(objects) == 3 and len(meshes) == 2 and len(assemblies) == 1
    by_mat = {}
    for obj in meshes:
        assert obj.get("pid") == groups[0].get("id") and obj.get("type") == "model"
        assert obj.get(f"{PROD}UUID")
        by_mat[bases[int(obj.get("pindex"))][0]] = obj
    rows = {r["material"]: r for r in ticket["materials"]}
    for mat, obj in by_mat.items():
        n_tri = len(obj.findall(f"{CORE}mesh/{CORE}triangles/{CORE}triangle"))
        assert n_tri == rows[mat]["triangles"]
    # one build item, the object holding both bodies as components (identity transforms): a slicer that
    # arranges build items on the tray moves the two materials together
    components = assemblies[0].findall(f"{CORE}components/{CORE}component")
    assert sorted(c.get("objectid") for c in components) == sorted(o.get("id") for o in meshes)
    assert all(c.get("transform") is None and c.get(f"{PROD}UUID") for c in components)
    items = root.findall(f"{CORE}build/{CORE}item")
    assert len(items) == 1 and root.find(f"{CORE}build").get(f"{PROD}UUID")
    assert items[0].get("objectid") == assemblies[0].get("id") and items[0].get(f"{PROD}UUID")
    assert "load orthosis.3mf: one object (orthosis) holding both bodies, 1 build item" in \
        (out / "ticket.md").read_text(encoding="utf-8")
    t = np.array([float(x) for x in items[0].get("transform").split()]).reshape(4, 3)
    np.testing.assert_allclose(t[:3], np.eye(3), atol=1e-7)          # not rotated: the pattern fits as is
    # metadata: design parameters and software version; the design's "case" never leaves the stage
    meta = {m.get("name"): m.text for m in root.findall(f"{CORE}metadata")}
    assert meta["Application"].startswith("orthosis ")
    custom = {k.split(":", 1)[1]: v for k, v in meta.items() if ":" in k}
    assert {"design_parameters", "design_metrics", "fabrication_parameters", "software_version"} <= set(custom)
    assert json.loads(custom["design_parameters"])["polygon_degree"] == 5
    assert "patient_label" not in custom
    xml_text = zipfile.ZipFile(out / "orthosis.3mf").read("3D/3dmodel.model").decode()
    assert "jane_doe" not in xml_text and METADATA_NAMESPACE in xml_text
    # geometry: vertices/triangles straight from the XML (trimesh's 3MF loader needs networkx,
    # which is not installed), placed by the build item transform, checked with trimesh
    placed = []
    for c in components:
        obj = next(o for o in meshes if o.get("id") == c.get("objectid"))
        v = np.array([[float(x.get(k)) for k in "xyz"] for x in obj.iter(f"{CORE}vertex")])
        f = np.array([[int(x.get(k)) for k in ("v1", "v2", "v3")] for x in obj.iter(f"{CORE}triangle")])
        placed.append(trimesh.Trimesh(v @ t[:3] + t[3], f, process=True))
    assert all(g.is_watertight and g.is_winding_consistent and g.volume > 0 for g in placed)
    vols = sorted(g.volume for g in placed)
    want = sorted(r["volume_mm3"] for r in ticket["materials"])
    np.testing.assert_allclose(vols, want, rtol=1e-4)
    lo = np.min([g.bounds[0] for g in placed], axis=0)
    hi = np.max([g.bounds[1] for g in placed], axis=0)
    assert lo[2] == pytest.approx(0.0, abs=1e-4)
    # centred to within the 0.01 mm the translation is rounded to (a 3MF transform keeps 6 digits)
    np.testing.assert_allclose(0.5 * (lo[:2] + hi[:2]), [TRAY[0] / 2, TRAY[1] / 2], atol=5.1e-3)
    assert np.all(lo >= -1e-4) and np.all(hi <= np.array(TRAY) + 1e-4)


def test_written_bodies_do_not_overlap(run_a):
    """Independent of the stage's own check: reload the STLs and intersect them with manifold3d."""
    import trimesh
    from manifold3d import Manifold, Mesh

    out, _ = run_a
    solids = []
    for name in ("panels_VeroWhitePlus.stl", "creases_Agilus30Black.stl"):
        m = trimesh.load(out / name, process=True)       # merge STL's per-face vertices
        assert m.is_watertight
        solids.append(Manifold(Mesh(vert_properties=np.asarray(m.vertices, dtype=np.float32),
                                    tri_verts=np.asarray(m.faces, dtype=np.uint32))))
    a, b = solids
    union = (a + b).volume()
    assert (a ^ b).volume() <= 1e-6 * union
    assert union == pytest.approx(a.volume() + b.volume(), rel=1e-6)


def test_byte_identical_3mf(run_a, run_b):
    assert (run_a[0] / "orthosis.3mf").read_bytes() == (run_b[0] / "orthosis.3mf").read_bytes()
    assert run_a[1]["files"]["3mf"]["sha256"] == run_b[1]["files"]["3mf"]["sha256"]


def test_ticket_contents(run_a):
    out, ticket = run_a
    t = json.loads((out / "ticket.json").read_text())
    assert t["supports"]["needed"] is False
    assert t["thumb_hole"]["cut"] is True and t["closure"]["kind"] == "holes" and t["closure"]["pairs"] == 6
    fc = t["fold_check"]
    assert fc["ok"] and len(fc["creases"]) == fc["crease_count"] > 0
    assert fc["safety_factor"] == 4 and fc["elongation_at_break"] == 2.2
    assert set(fc["folded_solid"]) >= {"panel_collisions", "max_penetration_mm", "max_arm_intrusion_mm", "ok"}
    assert fc["folded_solid"]["panel_collisions"] == 0 and fc["folded_solid"]["ok"]
    assert 0.0 <= fc["folded_solid"]["max_arm_intrusion_mm"] <= 2.0
    for r in t["materials"]:
        assert r["mass_g_estimate"] == pytest.approx(r["volume_cm3"] * r["density_g_cm3"], abs=0.01)
    assert "case" not in t["design"]["parameters"]
    assert t["placement"]["bounds_min_mm"][2] == 0.0
    md = (out / "ticket.md").read_text(encoding="utf-8")
    assert "estimate" in md and "No support material is needed" in md and "Fold check" in md


def test_no_thumb_hole_without_thumb_plane(inputs, run_b, tmp_path):
    """Without a thumb plane no hole is cut, and the folded solid shows the thumb crossing the sheet."""
    with pytest.raises(InputError, match=r"^folded solid: the inner face of face \d+ cuts [\d.]+ mm into the arm .*"
                                         r"design\.max_protrusion_mm 0\.5\); expected a thumb hole"):
        run_fabrication(inputs["fold"], inputs["design"], inputs["points"], tmp_path, {"render": False},
                        crop=CROP_NO_THUMB)
    assert not (tmp_path / "orthosis.3mf").exists()
    t = run_fabrication(inputs["fold"], inputs["design"], inputs["points"], tmp_path,
                        {"render": False, "fold_check": "warn"}, crop=CROP_NO_THUMB)
    assert t["thumb_hole"]["cut"] is False
    assert t["embodiment"]["union_volume_mm3"] > run_b[1]["embodiment"]["union_volume_mm3"] + 300.0
    fs = t["fold_check"]["folded_solid"]
    assert not fs["ok"] and not t["fold_check"]["ok"] and fs["max_arm_intrusion_mm"] > 2.0
    # the thumb tube (root (40, 0, 200), direction (0.8, 0, 0.6)) crosses the sheet on the +x side near z = 205
    assert fs["arm_intrusion"]["worst_point_mm"][0] > 30.0 and 185.0 < fs["arm_intrusion"]["worst_point_mm"][2] < 230.0


def test_part_too_big_for_the_tray_is_refused(inputs, tmp_path):
    opts = {"render": False, "printer": {"tray_mm": [200, 150, 200]}}
    with pytest.raises(InputError, match=r"extent 3\d\d\.\d x 2\d\d\.\d x 3\.0 mm does not fit .* tray 200 x 150 x 200 mm"):
        run_fabrication(inputs["fold"], inputs["design"], None, tmp_path, opts, crop=CROP_NO_THUMB)
    assert not (tmp_path / "orthosis.3mf").exists()


def test_part_rotated_to_fit_a_narrow_tray(inputs, tmp_path):
    opts = {"render": False, "printer": {"name": "narrow", "tray_mm": [300, 480, 100], "margin_mm": 5}}
    t = run_fabrication(inputs["fold"], inputs["design"], None, tmp_path, opts, crop=CROP_NO_THUMB)
    assert t["placement"]["rotation_deg"] != 0.0
    assert t["readback"]["warnings"] == 0
    lo, hi = np.array(t["readback"]["placed_bounds_mm"])
    assert np.all(lo >= [5 - 1e-3, 5 - 1e-3, -1e-6]) and np.all(hi <= [295 + 1e-3, 475 + 1e-3, 100])


def test_patient_label_only_when_configured(inputs, tmp_path):
    t = run_fabrication(inputs["fold"], inputs["design"], None, tmp_path,
                        {"render": False, "patient_label": "trial 7, <b>left</b> arm", "closure": {"kind": "slots",
                                                                                      "slot_length_mm": 12}},
                        crop=CROP_NO_THUMB)
    assert t["patient_label"] == "trial 7, <b>left</b> arm" and t["closure"]["kind"] == "slots"
    meta = {m.get("name"): m.text for m in _model(tmp_path / "orthosis.3mf").findall(f"{CORE}metadata")}
    assert any(k.endswith(":patient_label") and v == "trial 7, <b>left</b> arm" for k, v in meta.items())
    # in ticket.md the label is text, never markup
    assert "Label: trial 7, \\<b\\>left\\</b\\> arm" in (tmp_path / "ticket.md").read_text()


def test_cli_in_process(inputs, tmp_path, capsys):
    from orthosis.cli import main

    crop_json = tmp_path / "crop.json"         # the crop stage's record of the crop it applied
    crop_json.write_text(json.dumps({**CROP_NO_THUMB, "thumb_plane": False, "counts": {}}))
    args = ["fabricate", "--fold", str(inputs["fold"]), "--design", str(inputs["design"]),
            "--out-dir", str(tmp_path), "--options", json.dumps({"render": False, "thickness_mm": 2.5}),
            "--crop", str(crop_json)]
    assert main(args) == 0
    ticket = json.loads((tmp_path / "ticket.json").read_text())
    assert ticket["placement"]["extent_mm"][2] == pytest.approx(2.5)
    assert main(args[:-4] + ["--options", json.dumps({"colour": 1})]) == 2
    assert "unknown key" in capsys.readouterr().err


def test_read_back_catches_wrong_material_open_mesh_and_off_tray(tmp_path):
    from fabrication.threemf import PrintBody, ThreeMFError, check_3mf, write_3mf

    v = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 3]], dtype=np.float64)
    t = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    body = PrintBody("tet", "VeroWhitePlus", (240, 240, 235, 255), v, t)
    place = np.column_stack([np.eye(3), [100.0, 100.0, 0.0]])
    path = tmp_path / "t.3mf"
    encoding = locale.getpreferredencoding(False)
    write_3mf(path, [body], place, {"Application": "test"})
    assert check_3mf(path, [body], place, TRAY)["warnings"] == 0
    assert locale.getpreferredencoding(False) == encoding       # lib3mf's writer sets LC_ALL=C; undone
    other = PrintBody("tet", "Agilus30Black", (45, 45, 45, 255), v, t)
    with pytest.raises(ThreeMFError, match="material"):
        check_3mf(path, [other], place, TRAY)
    with pytest.raises(ThreeMFError, match="outside the tray"):
        check_3mf(path, [body], place, (50.0, 50.0, 200.0))
    with pytest.raises(ThreeMFError, match="objects"):
        check_3mf(path, [body, PrintBody("tet 2", "VeroWhitePlus", (240, 240, 235, 255), v, t)], place, TRAY)
    open_body = PrintBody("tet", "VeroWhitePlus", (240, 240, 235, 255), v, t[:3])
    write_3mf(path, [open_body], place, {"Application": "test"})
    with pytest.raises(ThreeMFError, match="not manifold"):
        check_3mf(path, [open_body], place, TRAY)


def test_read_back_refuses_separate_build_items(tmp_path):
    """The layout before the assembly, one build item per body: a slicer may arrange the two items apart,
    so the strict read-back refuses it, and the independent reader sees two build items."""
    import lib3mf

    from fabrication.threemf import PrintBody, ThreeMFError, check_3mf
    from print_job import read_3mf

    v = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 3]], dtype=np.float64)
    t = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    bodies = [PrintBody("a", "VeroWhitePlus", (240, 240, 235, 255), v, t),
              PrintBody("b", "Agilus30Black", (45, 45, 45, 255), v + [10, 0, 0], t)]
    wrapper = lib3mf.get_wrapper()
    model = wrapper.CreateModel()
    model.SetUnit(lib3mf.ModelUnit.MilliMeter)
    group = model.AddBaseMaterialGroup()
    transform = wrapper.GetTranslationTransform(100.0, 100.0, 0.0)
    for b in bodies:
        mesh = model.AddMeshObject()
        mesh.SetName(b.name)
        mesh.SetGeometry([lib3mf.Position((lib3mf.ctypes.c_float * 3)(*p)) for p in b.vertices_mm.tolist()],
                         [lib3mf.Triangle((lib3mf.ctypes.c_uint32 * 3)(*f)) for f in b.triangles.tolist()])
        mesh.SetObjectLevelProperty(group.GetUniqueResourceID(),
                                    group.AddMaterial(b.material, wrapper.RGBAToColor(*b.color_rgba)))
        model.AddBuildItem(mesh, transform)
    path = tmp_path / "separate.3mf"
    saved = locale.setlocale(locale.LC_ALL)
    model.QueryWriter("3mf").WriteToFile(str(path))
    locale.setlocale(locale.LC_ALL, saved)
    with pytest.raises(ThreeMFError, match="0 components objects, expected 1.*2 build items, expected 1"):
        check_3mf(path, bodies, np.column_stack([np.eye(3), [100.0, 100.0, 0.0]]), TRAY)
    assert [b["components"] for b in read_3mf(path)["build"]] == [["a"], ["b"]]


def test_cli_from_the_crop_stages_outputs_prints_the_same_part(inputs, run_b, tmp_path):
    """The workflow's path: the crop stage writes the cropped arm, the thumb-side points and the crop
    it applied; fabricate reads those (not the uncropped cloud and the config's crop) and cuts the
    same thumb hole, so the 3MF is byte for byte the one made from the whole cloud."""
    from orthosis.cli import main
    from reconstruction.cli_crop import crop_cloud
    from reconstruction.options import CropOptions

    crop_dir = tmp_path / "crop"
    crop_dir.mkdir()
    crop_cloud(inputs["points"], crop_dir / "cropped.ply", CropOptions.from_dict(CROP),
               thumb_path=crop_dir / "thumb.ply", record_path=crop_dir / "crop.json")
    record = json.loads((crop_dir / "crop.json").read_text())
    assert record["thumb_plane"] and record["counts"]["thumb_side"] > 0
    assert [p["name"] for p in record["planes"]] == [p["name"] for p in CROP["planes"]]
    out = tmp_path / "fab"
    assert main(["fabricate", "--fold", str(inputs["fold"]), "--design", str(inputs["design"]),
                 "--cloud", str(crop_dir / "cropped.ply"), "--thumb", str(crop_dir / "thumb.ply"),
                 "--crop", str(crop_dir / "crop.json"), "--out-dir", str(out),
                 "--options", json.dumps({"render": False})]) == 0
    assert (out / "orthosis.3mf").read_bytes() == (run_b[0] / "orthosis.3mf").read_bytes()
    ticket = json.loads((out / "ticket.json").read_text())
    assert ticket["thumb_hole"]["cut"] and ticket["thumb_hole"] == run_b[1]["thumb_hole"]
    assert ticket["fold_check"]["folded_solid"]["ok"]
