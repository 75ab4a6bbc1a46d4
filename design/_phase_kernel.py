"""Compiled kernel of the initial guess's phase search (design.optimize_batch.initial_guess).

For each design, ring c takes the candidate phase k whose vertices' polar angles
are closest to ring c-1's plus half a step: argmin_k sum_i diff_{k,i}^2 with
diff = mod(ang_{k,i} - (prev_i + pi/n) + pi, 2 pi) - pi.  NumPy computes the
(B, K, n) array of diff and sums it; this kernel computes the same numbers in
the same order without the temporaries, and stops summing a candidate as soon
as its partial sum reaches the best so far:

- mod is NumPy's float remainder (npy_divmod): fmod (LLVM frem), plus the divisor where the
  signs differ, +0.0 where it is zero: fmod is exact, so the result is NumPy's to the bit;
- the sum over i is NumPy's pairwise summation of a contiguous row, which for
  fewer than 8 terms is the plain running sum from 0.0; the kernel is used only
  there (n < 8), where a running sum of non-negative terms never decreases, so a
  candidate whose partial sum already reaches the best cannot win (np.argmin keeps
  the first of equal minima, and so does the strict comparison here).

No fastmath: IEEE operations in NumPy's order.  Cached like design._lm_kernel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MAX_TERMS = 7          # NumPy sums fewer than 8 terms as a running sum (pairwise blocks from 8 on)


@njit(cache=True, error_model="numpy")
def _npy_mod(a, b):
    """np.mod(a, b) for float64 (NumPy's npy_divmod remainder), b != 0."""
    mod = np.fmod(a, b)         # LLVM frem: C fmod, exact
    if mod != 0.0:
        if (b < 0.0) != (mod < 0.0):
            mod += b
    else:
        mod = math.copysign(0.0, b)
    return mod


@njit(cache=True, error_model="numpy")
def best_phases(ang, inv, prev, half_step, two_pi, pi, k_out):
    """k_out (B,) int64: for design b, argmin over k of sum_i diff(ang[inv[b], k, i], prev[b, i])^2.

    ang (U, K, n) float64: the candidates' vertex polar angles (rad) per distinct ellipse;
    inv (B,) int64: each design's ellipse; prev (B, n) float64: ring c-1's vertex polar angles
    (rad); half_step = pi / n, two_pi, pi: the Python floats NumPy's code uses.
    """
    B, n = prev.shape
    K = ang.shape[1]
    t = np.empty(n)
    for b in range(B):
        for i in range(n):
            t[i] = prev[b, i] + half_step
        a = ang[inv[b]]
        best = np.inf
        kb = 0
        for k in range(K):
            s = 0.0
            for i in range(n):
                d = _npy_mod(a[k, i] - t[i] + pi, two_pi) - pi
                s += d * d
                if s >= best:
                    break
            if s < best:
                best = s
                kb = k
        k_out[b] = kb
