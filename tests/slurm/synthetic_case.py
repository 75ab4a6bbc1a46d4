"""A small, self-contained sweep case: ellipses.json and cropped.ply of design.ellipse_set.demo_forearm.

Used by the sweep tests, the Slurm test and bench/bench_sweep.py so that none
of them needs the reconstruction stages.  The cloud samples the smooth surface
swept by the demo ellipses (interpolated every 1 mm in z) with a 0.3 mm radial
ripple, so a tangent polygon around the ellipses has most points inside it.

    python tests/slurm/synthetic_case.py OUT_DIR      # writes OUT_DIR/ellipses.json, OUT_DIR/cropped.ply
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def demo_cloud(step_z_mm: float = 1.0, n_angles: int = 120) -> np.ndarray:
    """(N, 3) mm points on the surface through the demo ellipses (z 30..250 mm)."""
    from design.ellipse_set import demo_forearm

    fine = demo_forearm(step_mm=step_z_mm)
    t = np.linspace(0.0, 2.0 * np.pi, n_angles, endpoint=False)
    ripple = 1.0 + 0.3 / 35.0 * np.sin(7 * t)[None, :] * np.cos(0.2 * fine.heights_mm)[:, None]
    x = fine.a_mm[:, None] * np.cos(t) * ripple
    y = fine.b_mm[:, None] * np.sin(t) * ripple
    ct, st = np.cos(fine.theta_rad)[:, None], np.sin(fine.theta_rad)[:, None]
    X = ct * x - st * y + fine.center_mm[:, None, 0]
    Y = st * x + ct * y + fine.center_mm[:, None, 1]
    Z = np.broadcast_to(fine.heights_mm[:, None], X.shape)
    return np.stack([X, Y, Z], axis=-1).reshape(-1, 3)


def write_case(out_dir: str | Path) -> tuple[Path, Path]:
    """Write ellipses.json (every 5 mm, 30..250 mm) and cropped.ply into ``out_dir``."""
    from design.ellipse_set import demo_forearm
    from pipeline.io import write_json, write_points_ply

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    E = demo_forearm()
    write_json(out / "ellipses.json", {"ellipses": E.to_records(), "rejected": []})
    write_points_ply(out / "cropped.ply", demo_cloud())
    return out / "ellipses.json", out / "cropped.ply"


if __name__ == "__main__":
    for p in write_case(sys.argv[1] if len(sys.argv) > 1 else "."):
        print(p)
