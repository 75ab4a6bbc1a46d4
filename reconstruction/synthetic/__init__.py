"""Synthetic forearm-on-a-ChArUco-board dataset: analytic arm, exact ground truth, ray-cast phone photos."""
