"""Index arrays of Eq. 10's penalised problem that depend on (ζ, n) only, shared by the per-design
solver (design.optimize) and the batched one (design.optimize_batch)."""

from __future__ import annotations

from functools import lru_cache
from types import SimpleNamespace

import numpy as np

from design import yoshimura as yo

PHASE_SAMPLES = 360   # 1 deg resolution of the initial guess's phase search; LM refines


@lru_cache(maxsize=32)
def problem_index(zeta: int, n: int) -> SimpleNamespace:
    """Index arrays of the penalised problem that depend on (ζ, n) only (read-only, cached)."""
    N = zeta * n
    topo = yo.topology(zeta, n)
    vid = np.arange(N)
    nxt = (vid // n) * n + (vid % n + 1) % n          # P_{c,i+1}
    prv = (vid // n) * n + (vid % n - 1) % n          # P_{c,i-1}
    # Corners (face, k) at inner vertices: their angles sum to the 2 pi of
    # Eq. 10d.  v = corner vertex, p, q = the face's other two vertices.
    faces = topo.faces
    v, p, q = faces.ravel(), np.roll(faces, -1, axis=1).ravel(), np.roll(faces, -2, axis=1).ravel()
    inner_row = np.full(N, -1)
    inner_row[topo.inner] = np.arange(len(topo.inner))
    keep = inner_row[v] >= 0
    cv, cp, cq = v[keep], p[keep], q[keep]
    crow = inner_row[cv]
    # Jacobian column of each of a corner angle's 6 phi-derivatives: vertex u
    # depends on phi_u ("self") and phi_nxt(u) ("next").
    cols = np.stack([cv, nxt[cv], cp, nxt[cp], cq, nxt[cq]], axis=1)
    ns = SimpleNamespace(
        vid=vid, nxt=nxt, prv=prv, nn=nxt[nxt], ring_of=vid // n,
        wrap=np.where(vid % n == n - 1, 2.0 * np.pi, 0.0),      # gap n-1 closes through 2 pi
        cv=cv, cp=cp, cq=cq, crow=crow, n_inner=len(topo.inner),
        cflat=(crow[:, None] * N + cols).ravel(),
        gap_matrix=np.eye(N)[nxt] - np.eye(N),          # gaps(x + s) = gaps(x) + gap_matrix @ s
    )
    for val in ns.__dict__.values():
        if isinstance(val, np.ndarray):
            val.setflags(write=False)
    return ns
