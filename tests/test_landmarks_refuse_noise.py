"""A cloud that is no arm (uniform noise in a box, a Gaussian blob, a cylinder of noise) is refused at
the landmarks stage in one line, rather than given invented landmarks; nothing is written."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import stagegraph
from orthosis.cli import main
from pipeline.config import validate_config


def _noise(kind: str, rng: np.random.Generator) -> np.ndarray:
    if kind == "box":
        return rng.uniform(-100, 100, size=(50_000, 3)) + [0, 0, 150]
    if kind == "blob":
        return rng.normal(size=(50_000, 3)) * [40, 40, 120] + [0, 0, 200]
    t, z = rng.uniform(0, 2 * np.pi, 50_000), rng.uniform(0, 300, 50_000)      # a straight tube: no wrist, no hand
    r = 40 + rng.normal(scale=2.0, size=50_000)
    return np.stack([r * np.cos(t), r * np.sin(t), z], axis=1)


@pytest.mark.parametrize("kind", ["box", "blob", "tube"])
def test_noise_gets_no_landmarks(kind, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    cloud = tmp_path / "results/c/reconstruction/points.ply"
    cloud.parent.mkdir(parents=True)
    trimesh.PointCloud(_noise(kind, np.random.default_rng(7))).export(cloud)
    (tmp_path / "scan.ply").write_bytes(cloud.read_bytes())
    config = validate_config({"case": "c", "input": {"scan": "scan.ply"}}, "c.yaml")
    s = stagegraph.STAGES["landmarks"]
    args = stagegraph.command("landmarks", config, stagegraph.paths(s.inputs(config), "c"),
                              stagegraph.paths(s.outputs(config), "c"))
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "landmarks" in err[0] and "by hand" in err[0], err
    assert not (tmp_path / "results/c/landmarks.json").exists()
