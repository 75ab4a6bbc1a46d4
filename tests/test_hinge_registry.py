"""The hinge kinds' registry (mechanics/hinges): one module per kind, the names the config schema
accepts, and each kind's thicknesses as mechanics/hinge.py's model has them."""

from __future__ import annotations

import re

import numpy as np
import pytest
import yaml

from mechanics.hinge import HINGES, HingeSpec, collision_width_mm, crease_strains, groove_top_width_mm
from mechanics.hinges import CONTACT_CLEARANCE_MM, HingeKind, hinge_kind, hinge_kinds
from pipeline.config import SCHEMA_PATH
from pipeline.errors import InputError


def _hinge_schema() -> dict:
    return yaml.safe_load(SCHEMA_PATH.read_text())["properties"]["fabrication"]["properties"]["hinge"]


def test_the_registry_lists_full_and_membrane():
    assert hinge_kinds() == ("full", "membrane") == HINGES
    for name in hinge_kinds():
        kind = hinge_kind(name)
        assert isinstance(kind, HingeKind) and kind.name == name
        assert kind.description and "\n" not in kind.description


@pytest.mark.parametrize("name", ["notched", "", None, "Membrane"])
def test_an_unknown_kind_is_refused_in_one_line(name):
    with pytest.raises(InputError, match="^" + re.escape(f"fabrication.hinge: {name!r} is not accepted; expected "
                                                         "one of full, membrane") + "$"):
        hinge_kind(name)
    with pytest.raises(InputError, match=r"^fabrication\.hinge: 'notched' is not accepted; expected one of "
                                         r"full, membrane$"):
        HingeSpec("notched", 3.0, 1.0, 3.0, 0.5, 0.25)


def test_the_schema_accepts_exactly_the_registered_kinds():
    node = _hinge_schema()
    assert sorted(node["enum"]) == list(hinge_kinds())
    assert node["default"] in hinge_kinds()
    # the config check (pipeline/config.py, below mechanics) reads which kinds need h < t from the schema
    for name in hinge_kinds():
        kind = hinge_kind(name)
        refuses = False
        try:
            kind.validate(3.0, 3.0)
        except InputError:
            refuses = True
        kind.validate(3.0, 1.0)
        assert refuses == (name in node.get("x-thinner-than-sheet", [])), name


@pytest.mark.parametrize("name", hinge_kinds())
def test_each_kind_agrees_with_the_hinge_model(name):
    """H, H_c and the compliant layer of every kind as mechanics/hinge.py's formulas use them:
    a strain H |psi| / w, a collision width 2 H_c tan(psi / 2) + c, a groove top >= the width."""
    kind = hinge_kind(name)
    t, h = 3.0, 1.0
    spec = HingeSpec.from_fabrication({"hinge": name, "thickness_mm": t, "hinge_thickness_mm": h})
    H = kind.bending_thickness_mm(t, h)
    assert spec.hinge_thickness_mm == H and 0.0 < H <= t
    assert spec.hinge is kind
    Hc = kind.collision_height_mm(t, H)
    assert spec.collision_height_mm == Hc and 0.0 < Hc <= t
    layer = kind.compliant_layer_mm(t, H)
    assert spec.compliant_layer_mm == layer
    assert layer is None or 0.0 < layer < t
    assert kind.rigid_thickness_mm(t, H) == t - (layer or 0.0)
    psi = np.array([-60.0, 0.0, 30.0, 90.0])
    w = np.array([4.0, 4.0, 4.0, 4.0])
    tens, comp = crease_strains(psi, w, spec)
    np.testing.assert_allclose(tens, [H * np.radians(60.0) / 4.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(comp, [0.0, 0.0, H * np.radians(30.0) / 4.0, H * np.radians(90.0) / 4.0])
    np.testing.assert_allclose(collision_width_mm(psi, spec),
                               [0.0, 0.0, 2 * Hc * np.tan(np.radians(15.0)) + CONTACT_CLEARANCE_MM,
                                2 * Hc * np.tan(np.radians(45.0)) + CONTACT_CLEARANCE_MM])
    top = groove_top_width_mm(psi, w, spec)
    assert np.all(top >= w) and top[0] == w[0] and top[1] == w[1]
    if Hc < t:                 # the top corners, above H_c, are set back to meet at the design angle
        assert top[3] >= 2 * t * np.tan(np.radians(45.0)) + CONTACT_CLEARANCE_MM - 1e-12
    if layer is None:          # vertical walls through the whole thickness
        np.testing.assert_array_equal(top, w)
    assert kind.ticket_sentence({"hinge": name, "hinge_thickness_mm": H})


def test_the_output_writers_registry_runs_the_3mf_first():
    """The same pkgutil registry for the print formats (fabrication/writers): the 3MF first, then
    the STLs, under the file names fabrication.stage.output_names gives."""
    from fabrication.stage import FabricationOptions, output_names
    from fabrication.writers import Writer, writer, writers

    assert [w.name for w in writers()] == ["3mf", "stl"]
    assert all(isinstance(w, Writer) for w in writers())
    opts = FabricationOptions()
    names = output_names(opts)
    assert writer("3mf").files(opts) == [names["3mf"]] == ["orthosis.3mf"]
    assert writer("stl").files(opts) == [names["stl_rigid"], names["stl_compliant"]]
    with pytest.raises(KeyError, match="no output writer 'obj'"):
        writer("obj")
