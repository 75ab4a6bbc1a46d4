"""The Table 1 grid: subset counts, canonical order, sharding, options."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from design.sweep_grid import SweepGrid, SweepOptions, enumerate_subsets
from pipeline.errors import InputError

E_HEIGHTS = np.arange(30.0, 250.1, 5.0)   # the paper's E: 45 ellipses every 5 mm


def brute_force(h, zeta, gap):
    m = len(h)
    return [c for c in itertools.combinations(range(m), zeta)
            if c[0] == 0 and c[-1] == m - 1 and all(h[c[k + 1]] - h[c[k]] >= gap - 1e-9 for k in range(zeta - 1))]


def test_table1_counts_match_the_paper():
    grid = SweepGrid(E_HEIGHTS, SweepOptions())
    counts = grid.counts()
    assert counts["subsets_per_zeta"] == {"5": 1771, "6": 3060, "7": 1287, "8": 28}
    assert counts["subsets"] == 6146
    assert grid.n_designs == counts["designs"] == 36876


@pytest.mark.parametrize("heights", [np.arange(30.0, 141.0, 5.0),
                                     np.array([30, 35, 45, 50, 60, 62.5, 70, 90, 95, 120, 125, 150.0])])
def test_subsets_equal_brute_force_in_lexicographic_order(heights):
    for zeta in range(2, 7):
        got = enumerate_subsets(heights, zeta, 30.0)
        want = brute_force(heights, zeta, 30.0)
        assert got.tolist() == [list(c) for c in want]


def test_gap_tolerates_float_noise():
    h = np.array([30.0, 59.9999999999, 90.0])
    assert enumerate_subsets(h, 3, 30.0).tolist() == [[0, 1, 2]]


def test_canonical_order_and_design_lookup():
    opts = SweepOptions(cuts=(6, 5), polygon_degrees=(7, 5), weights=((10, 1), (1, 1)))
    grid = SweepGrid(np.arange(30.0, 181.0, 5.0), opts)
    specs = [grid.design(k) for k in range(grid.n_designs)]
    keys = [(s.zeta, s.subset_idx, s.polygon_degree) for s in specs]
    assert keys == sorted(keys)                            # by zeta, subset, n ...
    assert [s.weights for s in specs[:2]] == [(10.0, 1.0), (1.0, 1.0)]   # ... then w in config order
    assert all(s.heights_mm[0] == 30 and s.heights_mm[-1] == 180 for s in specs)
    assert {s.zeta for s in specs} == {5, 6}
    with pytest.raises(IndexError):
        grid.design(grid.n_designs)


def test_shards_partition_the_grid_and_mix_its_parameters():
    grid = SweepGrid(E_HEIGHTS, SweepOptions(limit=1000))
    parts = [grid.shard_ids(i, 7) for i in range(7)]
    assert np.array_equal(np.sort(np.concatenate(parts)), np.arange(1000))
    assert max(map(len, parts)) - min(map(len, parts)) <= 6          # at most one subset's designs apart
    # every shard of an even count holds both weight pairs and every n, half and a third each
    for shards in (2, 4, 8):
        for i in range(shards):
            specs = [grid.design(int(k)) for k in grid.shard_ids(i, shards)]
            w_share = np.mean([s.weights == grid.weights[0] for s in specs])
            n_share = np.mean([s.polygon_degree == grid.polygon_degrees[0] for s in specs])
            assert abs(w_share - 0.5) < 0.05 and abs(n_share - 1 / 3) < 0.05, (shards, i, w_share, n_share)
    assert len(SweepGrid(E_HEIGHTS, SweepOptions(limit=3)).shard_ids(5, 8)) == 0   # an empty shard is fine
    with pytest.raises(InputError):
        grid.shard_ids(7, 7)


def test_options_from_dict_roundtrip_and_errors():
    d = {"cuts": [5, 6], "min_gap_mm": 30, "polygon_degrees": [5], "weights": [[1, 1]], "shards": 4,
         "limit": None, "tol_length_mm": 20, "tol_developability_deg": 1, "score": {"twist_deg": {"weight": 2}}}
    opts = SweepOptions.from_dict(d)
    assert opts.score["twist_deg"] == {"weight": 2.0, "scale": 10.0}       # partial entries keep defaults
    assert opts.score["spacing_cv"]["weight"] == 1.0
    assert SweepOptions.from_dict(opts.to_dict()) == opts
    for bad in ({"cutz": [5]}, {"cuts": [1]}, {"weights": [[1, 2, 3]]}, {"shards": 0},
                {"score": {"nope": {"weight": 1}}}, {"score": {"twist_deg": {"weight": -1}}},
                {"score": {"twist_deg": {"scale": 0}}}, {"min_gap_mm": "x"}):
        with pytest.raises(InputError):
            SweepOptions.from_dict(d | bad)


def test_config_sweep_section_parses_as_the_rules_pass_it():
    """configs/config.yaml with schema defaults -> the JSON sweep.smk builds -> SweepOptions."""
    from pathlib import Path

    import yaml
    from snakemake.utils import validate

    repo = Path(__file__).resolve().parents[1]
    config = yaml.safe_load((repo / "configs/config.yaml").read_text())
    validate(config, str(repo / "workflow/schemas/config.schema.yaml"), set_default=True)
    d = {**config["sweep"], "tol_length_mm": config["design"]["tol_length_mm"],
         "tol_developability_deg": config["design"]["tol_developability_deg"], "design": {}}
    opts = SweepOptions.from_dict(d)
    assert opts.cuts == (5, 6, 7, 8) and opts.weights == ((1.0, 1.0), (10.0, 1.0))
    # the schema's defaults (docs/config.md) and the code's are the same numbers
    assert opts.score == SweepOptions().score
    assert (opts.runners_up, opts.surface_max_points) == (SweepOptions().runners_up, SweepOptions().surface_max_points)
    assert opts.max_crease_width_mm == SweepOptions().max_crease_width_mm == 6.0


def test_gather_gets_the_hinge_keys_of_the_fabrication_section():
    """Only the keys the hinge model reads reach the sweep (others must not rerun it); bad ones fail early."""
    from design.sweep_grid import hinge_options

    fab = {"crease_width_mm": 2.5, "thickness_mm": 4, "render": False, "printer": {"name": "x"},
           "materials": {"compliant": {"elongation_at_break_pct": 250, "density_g_cm3": 1.1},
                         "rigid": {"name": "Vero"}}}
    assert hinge_options(fab) == {"crease_width_mm": 2.5, "thickness_mm": 4,
                                  "materials": {"compliant": {"elongation_at_break_pct": 250}}}
    opts = SweepOptions.from_dict({"fabrication": fab})
    spec = opts.hinge()
    assert spec.min_width_mm == 2.5 and spec.thickness_mm == 4.0
    assert spec.allowable_tensile_strain == pytest.approx(2.5 / 4)      # 250 % at the default safety factor 4
    assert SweepOptions.from_dict(opts.to_dict()) == opts
    with pytest.raises(InputError, match=r"sweep.max_crease_width_mm: 2 is below fabrication.crease_width_mm \(2.5\)"):
        SweepOptions.from_dict({"fabrication": fab, "max_crease_width_mm": 2})
    # the keys kept are all the hinge model reads: same HingeSpec from the whole (validated) section
    from pathlib import Path

    import yaml
    from snakemake.utils import validate

    from mechanics.hinge import HingeSpec

    repo = Path(__file__).resolve().parents[1]
    config = yaml.safe_load((repo / "configs/config.yaml").read_text())
    config["fabrication"] = {"hinge": "membrane", "hinge_thickness_mm": 0.8, "crease_width_mm": 2.5, "thickness_mm": 4,
                             "materials": {"compliant": {"elongation_at_break_pct": 250, "safety_factor": 3,
                                                         "compression_allowable_pct": 20}}}
    validate(config, str(repo / "workflow/schemas/config.schema.yaml"), set_default=True)
    whole = HingeSpec.from_fabrication(config["fabrication"])
    assert SweepOptions.from_dict({"fabrication": config["fabrication"]}).hinge() == whole
    assert (whole.hinge_thickness_mm, whole.allowable_tensile_strain, whole.allowable_compressive_strain) == (0.8, 2.5 / 3, 0.2)
    with pytest.raises(InputError, match="fabrication.hinge: 'hinged' is not accepted"):
        SweepOptions.from_dict({"fabrication": {"hinge": "hinged"}})
