"""The CUDA dense path (pycolmap PatchMatch + fusion) on a few bundled views; skipped without CUDA."""

import pytest

pycolmap = pytest.importorskip("pycolmap")

pytestmark = [
    pytest.mark.cuda,
    pytest.mark.skipif(not pycolmap.has_cuda, reason="pycolmap built without CUDA (PyPI's pycolmap has none; "
                                                     "install pycolmap-cuda12 on a GPU machine)"),
]


def test_cuda_dense_path_gives_a_metric_cloud(tmp_path, ground_truth):
    import shutil

    import numpy as np

    from conftest import DATA
    from reconstruction.board import BoardSpec
    from reconstruction.options import InputOptions, ReconstructionOptions
    from reconstruction.reconstruct import run_reconstruction

    photos = tmp_path / "photos"
    photos.mkdir()
    for p in sorted((DATA / "images").glob("*.jpg"))[:16]:
        shutil.copy(p, photos / p.name)
    import yaml

    from conftest import REPO
    board = BoardSpec.from_dict(yaml.safe_load((REPO / "configs" / "config.yaml").read_text())["board"])
    report = run_reconstruction(photos, tmp_path / "rec", InputOptions.from_dict({"photos": str(photos)}), board,
                                ReconstructionOptions.from_dict({"dense": "cuda"}))
    assert report["dense"]["method"] == "cuda-patchmatch"
    assert report["points"] > 20_000
    from pipeline.io import read_points_ply
    pts = read_points_ply(tmp_path / "rec" / "points.ply")["points"]
    assert np.isfinite(pts).all() and np.ptp(pts[:, 2]) > 150      # an arm, in mm
