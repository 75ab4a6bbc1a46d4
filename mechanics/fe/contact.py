r"""Unilateral node-pair contact (fold stops) on a linear CalculiX model, by an active set.

CalculiX's gap elements (GAPUNI) only change state in a geometrically nonlinear step, and the
folded print's geometrically nonlinear solve meets a limit point (its thin membrane buckles in the
compressed grooves) well before the test moment.  Under small displacements the contact problem
is still nonlinear, but only through which stops touch, so it is solved here as the classical
Signorini problem by an active-set strategy (e.g. Hüeber & Wohlmuth 2005, Comput. Methods Appl.
Mech. Engrg 194): every round is one linear CalculiX solve with the active stops as exact
constraints, and the set changes until it is consistent.

A stop k joins node a_k to node b_k along the unit direction d_k (a -> b) with clearance c_k (mm):
its gap is ``g_k = c_k + (u_b - u_a) . d_k >= 0``.  An active stop is the linear constraint
``g_k = 0``, written as one *EQUATION with an auxiliary node whose first translation is
prescribed to ``-c_k``; its contact force is read as the internal nodal force of a_k along d_k
(a_k carries no load and no other constraint), ``lambda_k = -RF(a_k) . d_k >= 0`` in compression.
Each round drops the active stops in tension and adds the open ones that penetrate; the set is
consistent when no active stop pulls and no open one overlaps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mechanics.fe import ccx

GAP_TOL_MM = 1e-4        # an open stop closer than this is not a penetration (solver round-off is ~1e-9 mm)
FORCE_TOL_N = 1e-6       # an active stop pulling less than this is not in tension
MAX_ROUNDS = 25          # active-set rounds before the contact is declared unsettled


@dataclass(frozen=True)
class Stops:
    """K contact pairs: a, b (K,) 0-based node indices, d (K, 3) unit directions a -> b,
    clearance_mm (K,).  Every node is in at most one pair (its internal force is that pair's)."""

    a: np.ndarray
    b: np.ndarray
    d: np.ndarray
    clearance_mm: np.ndarray

    def __len__(self) -> int:
        return len(self.a)

    @classmethod
    def from_pairs(cls, pairs: list[tuple[int, int, np.ndarray, float]], excluded: set[int] | None = None) -> "Stops":
        """From (a, b, unit d, clearance) tuples, keeping the first pair of each node and none that
        touches ``excluded`` (nodes in other constraints, whose internal force is not the stop's)."""
        seen = set(excluded or ())
        keep = []
        for a, b, d, c in pairs:
            if a in seen or b in seen or a == b:
                continue
            seen.update((a, b))
            keep.append((a, b, d, c))
        if not keep:
            return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0))
        return cls(np.array([p[0] for p in keep], dtype=np.int64), np.array([p[1] for p in keep], dtype=np.int64),
                   np.array([np.asarray(p[2], dtype=np.float64) for p in keep]),
                   np.array([float(p[3]) for p in keep]))

    def gaps(self, u_mm: np.ndarray) -> np.ndarray:
        """(K,) gaps (mm) under nodal displacements u_mm (N, 3)."""
        return self.clearance_mm + np.einsum("ij,ij->i", u_mm[self.b] - u_mm[self.a], self.d)


def model_text(stops: Stops, active: np.ndarray, first_aux_node: int) -> str:
    """Deck lines (model data) that make the ``active`` (K,) stops exact constraints, and the
    node sets NSTOPA, NSTOPB (1-based) every round prints."""
    out = ["*NSET,NSET=NSTOPA\n" + _ids(stops.a + 1), "*NSET,NSET=NSTOPB\n" + _ids(stops.b + 1)]
    idx = np.flatnonzero(active)
    if not len(idx):
        return "".join(out)
    aux = first_aux_node + np.arange(len(idx))
    out.append("*NODE\n" + "".join(f"{n},0.,0.,0.\n" for n in aux))
    lines = ["*EQUATION"]
    for k, n in zip(idx, aux):
        d = stops.d[k]
        dep = int(np.argmax(np.abs(d)))        # the dependent term: a's largest direction component
        terms = [(int(stops.a[k]) + 1, dep + 1, -d[dep])]
        terms += [(int(stops.a[k]) + 1, j + 1, -d[j]) for j in range(3) if j != dep and abs(d[j]) > 1e-12]
        terms += [(int(stops.b[k]) + 1, j + 1, d[j]) for j in range(3) if abs(d[j]) > 1e-12]
        terms.append((int(n), 1, -1.0))
        lines.append(str(len(terms)))
        # CalculiX reads at most four terms (12 entries) per line
        lines += [",".join(f"{node},{dof},{coef:.12g}" for node, dof, coef in terms[i:i + 4])
                  for i in range(0, len(terms), 4)]
    out.append("\n".join(lines) + "\n")
    out.append("*BOUNDARY\n" + "".join(f"{n},1,1,{-stops.clearance_mm[k]:.12g}\n{n},2,3\n"
                                        for k, n in zip(idx, aux)))
    return "".join(out)


def print_text() -> str:
    """Step lines that print what a round needs: displacements of both sides, forces of side a."""
    return ("*NODE PRINT,NSET=NSTOPA,FREQUENCY=1000\nU\n*NODE PRINT,NSET=NSTOPB,FREQUENCY=1000\nU\n"
            "*NODE PRINT,NSET=NSTOPA,FREQUENCY=1000\nRF\n")


@dataclass
class Settled:
    """The consistent round: its CalculiX result, the active set (K,), the gaps (K,) mm, the
    contact forces (K,) N (zero where open), and how many rounds it took."""

    result: ccx.Result
    active: np.ndarray
    gaps_mm: np.ndarray
    force_n: np.ndarray
    rounds: int


def solve(model: str, step: str, stops: Stops, first_aux_node: int, *, job: str, timeout_s: float, what: str,
          active: np.ndarray | None = None, threads: int = 1) -> Settled:
    """Solve ``model`` + ``step`` (a linear *STEP ... *END STEP) with the stops unilateral.
    ``active``: the starting set (default: none, i.e. the first round is the model without stops).
    Raises ccx.EngineError when the set does not settle in MAX_ROUNDS."""
    act = np.zeros(len(stops), dtype=bool) if active is None else np.asarray(active, dtype=bool).copy()
    tried: set[bytes] = set()
    at = step.rindex("*END STEP")
    step = step[:at] + print_text() + step[at:]
    seconds = 0.0
    for rounds in range(1, MAX_ROUNDS + 1):
        res = ccx.run(model + model_text(stops, act, first_aux_node) + step, job=job, threads=threads,
                      timeout_s=timeout_s, what=what)
        seconds += res.seconds
        res.seconds = seconds
        ua, ub = res.find("displacements", "NSTOPA").rows, res.find("displacements", "NSTOPB").rows
        u = {int(r[0]) - 1: r[1:4] for r in np.vstack([ua, ub])}
        rf = {int(r[0]) - 1: r[1:4] for r in res.find("forces", "NSTOPA").rows}
        du = np.array([u[b] - u[a] for a, b in zip(stops.a, stops.b)]).reshape(-1, 3)
        gaps = stops.clearance_mm + np.einsum("ij,ij->i", du, stops.d)
        force = np.array([-float(rf[a] @ d) for a, d in zip(stops.a, stops.d)])
        force = np.where(act, force, 0.0)
        release = act & (force < -FORCE_TOL_N)
        close = ~act & (gaps < -GAP_TOL_MM)
        if not release.any() and not close.any():
            return Settled(res, act, np.where(act, 0.0, gaps), force, rounds)
        tried.add(act.tobytes())
        new = (act & ~release) | close
        if new.tobytes() in tried and release.any():     # a cycle: release only the most tensile stop
            new = act | close
            new[int(np.argmin(np.where(release, force, np.inf)))] = False
        if new.tobytes() in tried:
            break
        act = new
    raise ccx.EngineError(f"{what}: the fold stops' contact did not settle in {MAX_ROUNDS} rounds "
                          f"(active-set cycling); raise the mesh density or turn stiffness.fold_stops off")


def _ids(ids: np.ndarray) -> str:
    ids = np.asarray(ids, dtype=np.int64)
    if not len(ids):
        return "\n"
    return "\n".join(",".join(str(int(i)) for i in ids[k:k + 16]) for k in range(0, len(ids), 16)) + "\n"
