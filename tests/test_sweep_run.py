"""sweep-shard / sweep-gather end to end on a small grid, and the rules under Snakemake."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from orthosis.cli import main

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "slurm"))
from synthetic_case import write_case  # noqa: E402

OPTS = {"limit": 12, "shards": 3, "tol_length_mm": 20, "tol_developability_deg": 1, "runners_up": 2}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    ellipses, cloud = write_case(d)
    opts = json.dumps(OPTS)
    shards = []
    for i in range(3):
        out = d / "shards" / f"{i}.csv"
        assert main(["sweep-shard", "--ellipses", str(ellipses), "--cloud", str(cloud), "--shard", str(i),
                     "--shards", "3", "--options", opts, "--out", str(out)]) == 0
        shards.append(out)
    figs = {k: d / f"{k}.png" for k in ("violations", "counts", "top")}
    gather = ["sweep-gather", "--shards-csv", *map(str, shards), "--ellipses", str(ellipses), "--cloud", str(cloud),
              "--options", opts, "--designs", str(d / "designs.csv"), "--selected", str(d / "selected.json")]
    assert main(gather) == 0
    assert main(["sweep-figures", "--designs", str(d / "designs.csv"), "--selected", str(d / "selected.json"),
                 "--ellipses", str(ellipses), "--cloud", str(cloud), "--options", opts,
                 "--fig-violations", str(figs["violations"]), "--fig-counts", str(figs["counts"]),
                 "--fig-top", str(figs["top"])]) == 0
    return {"dir": d, "ellipses": ellipses, "cloud": cloud, "shards": shards, "opts": opts, "gather": gather, "figs": figs}


def test_gather_writes_table_selection_and_figures(swept):
    d = swept["dir"]
    df = pd.read_csv(d / "designs.csv")
    assert df["design_id"].tolist() == list(range(12))
    sel = json.loads((d / "selected.json").read_text())
    w = sel["winner"]
    assert w is not None and 0 <= w["design_id"] < 12 and len(sel["runners_up"]) == 2
    assert w["heights_mm"][0] == 30 and w["heights_mm"][-1] == 250 and w["polygon_degree"] in (5, 6, 7)
    assert set(w["metrics"]) >= {"twist_deg", "spike_excess", "concave_share", "spacing_cv", "surface_distance_mm",
                                 "protrusion_share", "mean_length_violation_mm", "mean_developability_violation_deg"}
    assert sel["counts"]["evaluated"] == 12 and sel["counts"]["grid"]["designs"] == 36876
    assert df.loc[df.design_id == w["design_id"], "rank"].item() == 1
    assert w["metrics"]["surface_distance_mm"] > 0 and sel["dropped_metrics"] == []
    assert df.loc[df.passes_filter, "surface_distance_mm"].notna().all()
    assert sel["explanation"].startswith(f"{sel['counts']['passed']} of 12")
    # printability: fold angles from the shards, widths under the (default) hinge, the winner's realised form
    for c in ("max_valley_fold_deg", "max_mountain_fold_deg", "crease_width_needed_mm", "crease_margin",
              "crease_utilisation"):
        assert df[c].notna().all(), c
    assert (df.loc[df.passes_filter, "crease_width_needed_mm"] <= sel["filter"]["max_crease_width_mm"]).all()
    checked = sel["realised_check"]["checked"]
    assert checked[-1]["ok"] and checked[-1]["design_id"] == w["design_id"]
    assert w["realised"]["crease_width_needed_mm"] <= 6.0
    # the realised form moves the largest fold angles a few degrees at most (docs/selection.md)
    assert abs(w["realised"]["max_mountain_fold_deg"] - w["metrics"]["max_mountain_fold_deg"]) < 5.0
    for f in swept["figs"].values():
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_shards_and_selection_are_deterministic(swept, tmp_path):
    again = tmp_path / "0.csv"
    assert main(["sweep-shard", "--ellipses", str(swept["ellipses"]), "--cloud", str(swept["cloud"]), "--shard", "0",
                 "--shards", "3", "--options", swept["opts"], "--out", str(again)]) == 0
    a, b = (pd.read_csv(p).drop(columns="runtime_s") for p in (swept["shards"][0], again))
    pd.testing.assert_frame_equal(a, b)
    sel = tmp_path / "selected.json"
    args = list(swept["gather"])
    args[args.index("--selected") + 1] = str(sel)
    args[args.index("--designs") + 1] = str(tmp_path / "designs.csv")
    # the realised checks on two forked workers, computed ahead: the same files, byte for byte
    assert main(args + ["--workers", "2"]) == 0
    assert sel.read_bytes() == (swept["dir"] / "selected.json").read_bytes()
    assert (tmp_path / "designs.csv").read_bytes() == (swept["dir"] / "designs.csv").read_bytes()


def _gather_again(swept, tmp_path, **options):
    args = list(swept["gather"])
    args[args.index("--selected") + 1] = str(tmp_path / "selected.json")
    args[args.index("--designs") + 1] = str(tmp_path / "designs.csv")
    args[args.index("--options") + 1] = json.dumps(OPTS | options)
    assert main(args) == 0
    return json.loads((tmp_path / "selected.json").read_text()), pd.read_csv(tmp_path / "designs.csv")


def test_printable_designs_are_ranked_by_their_estimated_stiffness(swept, tmp_path):
    """The gather estimates the wrist rotation of the best-scored printable designs with the
    reduced model (design/stiffness_estimate.py) and scores it: weighted heavily, the winner is the
    stiffest design that passes; with no candidates, nothing is estimated and the score is the old one."""
    sel = json.loads((swept["dir"] / "selected.json").read_text())
    df = pd.read_csv(swept["dir"] / "designs.csv")
    est = df[df["wrist_rotation_deg"].notna()]
    assert sel["stiffness_ranking"]["candidates"] == len(est) > 0
    assert (est["wrist_bending_deg"] > 0).all() and (est["wrist_torsion_deg"] > 0).all()
    assert (est["wrist_rotation_deg"] == est[["wrist_bending_deg", "wrist_torsion_deg"]].max(axis=1)).all()
    assert sel["winner"]["metrics"]["wrist_rotation_deg"] > 0

    heavy = {"score": {"wrist_rotation_deg": {"weight": 1000, "scale": 1}}}
    sel_h, df_h = _gather_again(swept, tmp_path, **heavy)
    passing = df_h[df_h["passes_filter"] & df_h["wrist_rotation_deg"].notna()]
    assert sel_h["winner"]["metrics"]["wrist_rotation_deg"] == pytest.approx(passing["wrist_rotation_deg"].min())

    sel_0, df_0 = _gather_again(swept, tmp_path, stiffness_candidates=0)
    assert sel_0["stiffness_ranking"]["candidates"] == 0 and df_0["wrist_rotation_deg"].isna().all()
    assert "wrist_rotation_deg" not in sel_0["winner"]["score_terms"]


def test_gather_rejects_incomplete_or_foreign_shards(swept, tmp_path, capsys):
    args = list(swept["gather"])
    i = args.index("--shards-csv")
    missing = args[: i + 1] + [str(swept["shards"][0]), str(swept["shards"][1])] + args[i + 4:]
    missing[missing.index("--designs") + 1] = str(tmp_path / "d.csv")
    assert main(missing) == 2
    assert "missing" in capsys.readouterr().err
    foreign = list(args)
    foreign[foreign.index("--options") + 1] = json.dumps(OPTS | {"polygon_degrees": [6, 7]})
    foreign[foreign.index("--designs") + 1] = str(tmp_path / "d.csv")
    assert main(foreign) == 2
    assert "expected shards of the same ellipses and sweep options" in capsys.readouterr().err
    assert main(["sweep-shard", "--ellipses", str(swept["ellipses"]), "--shard", "0", "--options", "{bad",
                 "--out", str(tmp_path / "x.csv")]) == 2
    assert "--options: not valid JSON" in capsys.readouterr().err
    assert not (tmp_path / "d.csv").exists() and not (tmp_path / "x.csv").exists()


def _snakemake(args, cwd=REPO):
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "snakemake", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_rules_run_locally_with_the_default_profile(tmp_path):
    write_case(tmp_path / "results" / "sweep_demo")
    cfg = tmp_path / "config.yaml"
    cfg.write_text((REPO / "tests/slurm/config.yaml").read_text().replace("limit: 24", "limit: 6"))
    common = ["-s", "tests/slurm/Snakefile", "--directory", str(tmp_path), "--configfile", str(cfg)]
    dry = _snakemake(common + ["-n", "--workflow-profile", "profiles/slurm"])   # the Slurm profile parses
    assert dry.returncode == 0, dry.stderr[-2000:]
    assert re.search(r"^sweep_shard\s+2$", dry.stdout, re.M), dry.stdout
    assert re.search(r"^sweep_figures\s+1$", dry.stdout, re.M), dry.stdout
    run = _snakemake(common + ["--workflow-profile", "profiles/default"])
    assert run.returncode == 0, run.stderr[-3000:]
    sel = json.loads((tmp_path / "results/sweep_demo/sweep/selected.json").read_text())
    assert sel["counts"]["evaluated"] == 6
    assert (tmp_path / "logs/sweep_demo/sweep_shard_1.log").is_file()
