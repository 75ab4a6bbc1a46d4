"""The compiled phase search of the initial guess (design._phase_kernel) against NumPy's, bit for bit.

The batched initial guess with the kernel must give the same tangent angles, to the bit, as the
NumPy search it replaces and as the per-design design.optimize.initial_guess: random ring stacks
(near-circles, whose candidates nearly tie, included), every polygon degree the kernel takes and
a phase offset; and its remainder must be np.mod's for the values it meets and the awkward ones.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from design import optimize as O
from design._phase_kernel import MAX_TERMS, _npy_mod
from design.ellipse_set import demo_forearm
from design.optimize_batch import RingBatch, initial_guess


def _batch(rng, B: int, zeta: int, n: int, round_rings: bool) -> RingBatch:
    a = rng.uniform(25.0, 45.0, (B, zeta))
    b = a * (rng.uniform(0.999, 1.0, (B, zeta)) if round_rings else rng.uniform(0.55, 0.95, (B, zeta)))
    theta = rng.uniform(-math.pi, math.pi, (B, zeta))
    center = np.concatenate([rng.normal(0.0, 3.0, (B, zeta, 2)),
                             np.cumsum(rng.uniform(20.0, 50.0, (B, zeta, 1)), axis=1)], axis=2)
    return RingBatch(a, b, theta, center, n, np.ones((B, 2)), np.full(B, 20.0), np.full(B, 1.0))


@pytest.mark.parametrize("n", range(3, MAX_TERMS + 1))
@pytest.mark.parametrize("round_rings", [False, True])
def test_compiled_phase_search_is_numpys_to_the_bit(n, round_rings):
    rng = np.random.default_rng(100 * n + round_rings)
    batch = _batch(rng, 60, 6, n, round_rings)
    for phase0 in (0.0, 2.0 * math.pi / n / 3.0):
        ours = initial_guess(batch, phase0, compiled=True)
        numpy_search = initial_guess(batch, phase0, compiled=False)
        assert np.array_equal(ours, numpy_search)


def test_batched_guess_is_the_per_design_guess():
    rings = demo_forearm()
    subsets = [[0, 5, 12, 20, 30, len(rings) - 1], [0, 3, 9, 15, 22, 29, 36, len(rings) - 1]]
    for n in (5, 6, 7):
        for idx in subsets:
            r = rings.take(idx)
            batch = RingBatch(r.a_mm[None], r.b_mm[None], r.theta_rad[None], r.center_mm[None], n,
                              [[1.0, 1.0]], [20.0], [1.0])
            assert np.array_equal(initial_guess(batch)[0], O.initial_guess(r, n))


def test_remainder_is_numpys():
    rng = np.random.default_rng(3)
    two_pi = 2.0 * math.pi
    x = np.concatenate([rng.uniform(-5 * two_pi, 5 * two_pi, 20000),
                        np.array([0.0, -0.0, two_pi, -two_pi, 3 * two_pi, -3 * two_pi, math.pi, -math.pi,
                                  np.nextafter(two_pi, 0.0), np.nextafter(-two_pi, 0.0), 1e-300, -1e-300])])
    ours = np.array([_npy_mod(v, two_pi) for v in x])
    ref = np.mod(x, two_pi)
    assert np.array_equal(ours, ref)
    assert np.array_equal(np.signbit(ours), np.signbit(ref))
