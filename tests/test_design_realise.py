"""The realised folded form (design.realise) and its flat-vs-folded edge lengths (within 1 %) on the bundled arm.

Ground truth: the bundled synthetic arm's exact ellipses (data/synthetic_arm/ground_truth.json).
The FOLD frames are read back with json only and compared edge by edge.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import design.optimize as O
from design import yoshimura as yo
from design.ellipse_set import EllipseSet
from design.fold_file import write_fold
from design.realise import realise
from design.sweep import design_options
from design.sweep_grid import SweepGrid, SweepOptions
from design.tolerances import FLAT_STRAIN_BUDGET
from design.unfold import develop

GROUND_TRUTH = Path(__file__).resolve().parents[1] / "data" / "synthetic_arm" / "ground_truth.json"


@pytest.fixture(scope="module")
def arm() -> EllipseSet:
    return EllipseSet.from_records(json.loads(GROUND_TRUTH.read_text())["ellipses"], source=str(GROUND_TRUTH))


def _fold_strain(path: Path) -> float:
    d = json.loads(path.read_text())
    flat = np.array(d["vertices_coords"])
    fold = np.array(d["file_frames"][0]["vertices_coords"])
    e = np.array(d["edges_vertices"])
    lf = np.linalg.norm(flat[e[:, 0]] - flat[e[:, 1]], axis=1)
    l3 = np.linalg.norm(fold[e[:, 0]] - fold[e[:, 1]], axis=1)
    return float(np.abs(lf / l3 - 1).max())


def _filtered_designs(arm, count: int, seed: int = 5):
    """``count`` designs of the Table 1 grid within the paper's filter, drawn with a fixed seed."""
    opts = SweepOptions()
    grid = SweepGrid(arm.heights_mm, opts)
    rng = np.random.default_rng(seed)
    out = []
    for k in rng.permutation(grid.n_designs):
        spec = grid.design(int(k))
        rings = arm.take(list(spec.subset_idx))
        res = O.optimize_design(rings, design_options(spec, opts))
        m = res.metrics
        if m["mean_length_violation_mm"] <= 0.5 and m["mean_developability_violation_deg"] <= 1.0:
            out.append((spec, res))
        if len(out) == count:
            return out
    raise AssertionError("not enough filtered designs")


def test_fold_file_is_a_development_for_filtered_designs_of_the_bundled_arm(arm, tmp_path):
    """Flat vs folded edge lengths in the FOLD file agree within 1 % for filtered designs."""
    needed = 0
    for spec, res in _filtered_designs(arm, 8):
        fp = develop(res.vertices_mm)
        path = tmp_path / f"{spec.design_id}.fold"
        write_fold(path, fp)
        strain = _fold_strain(path)
        assert strain <= 0.01, (spec, strain)
        assert strain <= FLAT_STRAIN_BUDGET + 1e-6     # the contract; 1e-6 covers the file's 6 decimals
        if fp.designed_max_edge_strain > FLAT_STRAIN_BUDGET:
            needed += 1
            # the realised form moves only as far as the strain needs: about a millimetre, not centimetres
            assert 0.0 < fp.max_fold_deviation_mm <= 3.0
        else:
            assert fp.max_fold_deviation_mm == 0.0
            np.testing.assert_array_equal(fp.folded_mm, res.vertices_mm.reshape(-1, 3)[fp.topology.vertex_folded])
    assert needed >= 1     # the sample includes designs whose designed form alone would not develop within 0.5 %


def test_realised_form_keeps_a_developable_design_exactly(arm):
    # a cylinder (all rings equal) folds without defects: realisation is the identity
    rings = arm.subset([60, 100, 140, 180])
    cyl = EllipseSet(heights_mm=rings.heights_mm, a_mm=np.full(4, 30.0), b_mm=np.full(4, 30.0),
                     center_mm=np.c_[np.zeros((4, 2)), rings.heights_mm], theta_rad=np.zeros(4), source="cylinder")
    n = 6
    phi = 2 * np.pi * np.arange(n)[None, :] / n + (np.pi / n) * (np.arange(4) % 2)[:, None]
    fp = develop(yo.polygon_vertices(phi, cyl))
    assert fp.max_edge_strain < 1e-6 and fp.max_fold_deviation_mm == 0.0


def test_realise_meets_the_budget_and_stays_near_the_design(arm):
    rings = arm.subset([30, 65, 105, 140, 190, 220, 250])
    res = O.optimize_design(rings, O.DesignOptions(polygon_degree=6, weights=(1.0, 1.0)))
    fp0 = develop(res.vertices_mm, strain_budget=None)           # the designed form, best development
    topo = fp0.topology
    budget = 0.5 * fp0.max_edge_strain
    P = res.vertices_mm.reshape(-1, 3)
    r = realise(P, fp0.flat_mm, topo.edges, topo.vertex_folded, budget)
    assert r.max_edge_strain <= budget
    assert 0.0 < r.max_deviation_mm < 5.0
    # a tighter budget needs at least as much deviation
    r2 = realise(P, fp0.flat_mm, topo.edges, topo.vertex_folded, 0.25 * fp0.max_edge_strain)
    assert r2.max_deviation_mm >= r.max_deviation_mm - 1e-6
