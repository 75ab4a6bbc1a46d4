"""Closed-form verification of the FE engine (CalculiX) on decks this module writes.

Five linear cases, each a function returning ``{"name", "fe", "closed_form", "rel_error",
"seconds"}`` (``seconds``: the whole case, deck writing and engine run):

* :func:`cantilever_strip` -- a VeroWhitePlus strip clamped at one end with a tip force
  (C3D20R); tip deflection against Euler-Bernoulli ``P L^3 / (3 E I)``.
* :func:`tube_torsion` -- a thin-walled circular tube (C3D20R), one end fixed, the other turned
  by a moment on a ``*RIGID BODY``'s ROT NODE; twist against ``T L / (G J)``, ``J = 2 pi R^3 t``.
* :func:`hinge_strip_fold` -- one Agilus30 membrane strip between two rigid panels (the
  orthosis crease), one edge clamped, a moment about the crease line on a ``*RIGID BODY`` on the
  other edge; rotation against the plane-strain beam ``theta = M w / (E' I)``.
* :func:`lap_joint_force` -- two strips tied over a patch as a closure fastener is; the summed
  forces of the tied nodes against the load that passes through them (equilibrium).
* :func:`cantilever_on_stop` -- the strip of the first case landing on fold-stop contacts at its
  tip (mechanics/fe/contact.py); the contact force against ``P - 3 E I c / L^3``.

The meshes are structured 20-node hexahedra generated here in NumPy (the bodies are boxes and a
tube).  :data:`CASES` lists the case functions; :func:`run_all` runs them all.
"""

from __future__ import annotations

import math
import time

import numpy as np

from mechanics.fe import ccx, deck
from mechanics.fe.materials import AGILUS, VERO

# local (i, j, k) offsets, in half-element units, of the 20 nodes of a C3D20(R) in CalculiX order
_HEX20 = np.array([
    (0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0), (0, 0, 2), (2, 0, 2), (2, 2, 2), (0, 2, 2),
    (1, 0, 0), (2, 1, 0), (1, 2, 0), (0, 1, 0), (1, 0, 2), (2, 1, 2), (1, 2, 2), (0, 1, 2),
    (0, 0, 1), (2, 0, 1), (2, 2, 1), (0, 2, 1),
])


def hex20_grid(n: tuple[int, int, int], mapping, periodic_j: bool = False):
    """A structured mesh of n = (ni, nj, nk) C3D20 elements on the unit cube mapped by
    ``mapping(u, v, w) -> (x, y, z)`` (arrays in [0, 1]).  ``periodic_j`` closes the mesh in the
    second direction (a tube).  Returns (xyz (N, 3), conn (M, 20) 1-based, ijk (N, 3) half-grid
    indices of each node)."""
    ni, nj, nk = n
    gj, gk = 2 * nj + (0 if periodic_j else 1), 2 * nk + 1
    e = np.array([(a, b, c) for a in range(ni) for b in range(nj) for c in range(nk)]) * 2
    idx = e[:, None, :] + _HEX20[None, :, :]                     # (M, 20, 3) half-grid indices
    if periodic_j:
        idx[..., 1] %= gj
    flat = (idx[..., 0] * gj + idx[..., 1]) * gk + idx[..., 2]
    used, inverse = np.unique(flat.ravel(), return_inverse=True)
    conn = inverse.reshape(flat.shape) + 1
    i, rest = np.divmod(used, gj * gk)
    j, k = np.divmod(rest, gk)
    ijk = np.stack([i, j, k], axis=1)
    x, y, z = mapping(i / (2 * ni), j / (2 * nj), k / (2 * nk))
    return np.stack([x, y, z], axis=1).astype(np.float64), conn, ijk


def _case(name: str, fe: float, closed: float, t0: float, **extra) -> dict:
    return {"name": name, "fe": float(fe), "closed_form": float(closed),
            "rel_error": float(abs(fe - closed) / abs(closed)), "seconds": time.perf_counter() - t0, **extra}


def cantilever_strip(length_mm: float = 60.0, width_mm: float = 10.0, thickness_mm: float = 2.0,
                     force_n: float = 1.0, *, n: tuple[int, int, int] = (30, 2, 2), threads: int = 1) -> dict:
    """VeroWhitePlus strip (x along its length, z through its thickness) clamped at x = 0, a force
    P in -z spread equally over the tip face's nodes; the tip face's mean deflection against
    Euler-Bernoulli ``P L^3 / (3 E I)``, ``I = b h^3 / 12`` (shear deflection is (h/L)^2 smaller)."""
    t0 = time.perf_counter()
    L, b, h = length_mm, width_mm, thickness_mm
    xyz, conn, ijk = hex20_grid(n, lambda u, v, w: (u * L, v * b, w * h))
    clamp = np.flatnonzero(ijk[:, 0] == 0) + 1
    tip = np.flatnonzero(ijk[:, 0] == 2 * n[0]) + 1
    text = ("*HEADING\ncantilever strip\n" + deck.nodes(xyz) + deck.elements("C3D20R", "STRIP", conn)
            + deck.nset("CLAMP", clamp) + deck.nset("TIP", tip) + VERO.deck()
            + f"*SOLID SECTION,ELSET=STRIP,MATERIAL={VERO.name}\n"
            + "*STEP\n*STATIC\n*BOUNDARY\nCLAMP,1,3,0.\n*CLOAD\n"
            + "".join(f"{i},3,{-force_n / len(tip):.9g}\n" for i in tip)
            + "*NODE PRINT,NSET=TIP\nU\n*END STEP\n")
    res = ccx.run(text, threads=threads, what="cantilever verification")
    fe = -float(np.mean(res.find("displacements", "TIP").rows[:, 3]))
    closed = force_n * L**3 / (3.0 * VERO.young_mpa * b * h**3 / 12.0)
    return _case("cantilever_strip", fe, closed, t0, engine_seconds=res.seconds, unit="mm")


def tube_torsion(radius_mm: float = 30.0, wall_mm: float = 2.0, length_mm: float = 100.0, moment_nmm: float = 1000.0,
                 *, n: tuple[int, int, int] = (1, 48, 8), threads: int = 1) -> dict:
    """VeroWhitePlus tube (mean radius R, wall t, axis z) fixed at z = 0; the end z = L is one
    ``*RIGID BODY`` whose ROT NODE takes the moment T about z (*CLOAD on its DOF 3).  The ROT
    NODE's rotation against the thin-walled ``T L / (G J)``, ``J = 2 pi R^3 t`` (the exact
    ``pi/2 (Ro^4 - Ri^4)`` differs from it by 0.1 % here)."""
    t0 = time.perf_counter()
    R, t, L = radius_mm, wall_mm, length_mm

    def mapping(u, v, w):
        r, a = R - t / 2 + u * t, 2 * math.pi * v
        return r * np.cos(a), r * np.sin(a), w * L

    xyz, conn, ijk = hex20_grid(n, mapping, periodic_j=True)
    fixed = np.flatnonzero(ijk[:, 2] == 0) + 1
    end = np.flatnonzero(ijk[:, 2] == 2 * n[2]) + 1
    ref, rot = len(xyz) + 1, len(xyz) + 2
    text = ("*HEADING\ntube torsion\n" + deck.nodes(xyz) + deck.nodes(np.array([[0, 0, L], [0, 0, L]]), first=ref)
            + deck.elements("C3D20R", "TUBE", conn) + deck.nset("FIXED", fixed) + deck.nset("END", end)
            + deck.nset("ROT", [rot]) + VERO.deck() + f"*SOLID SECTION,ELSET=TUBE,MATERIAL={VERO.name}\n"
            + f"*RIGID BODY,NSET=END,REF NODE={ref},ROT NODE={rot}\n"
            + f"*STEP\n*STATIC\n*BOUNDARY\nFIXED,1,3,0.\n*CLOAD\n{rot},3,{moment_nmm:.9g}\n"
            + "*NODE PRINT,NSET=ROT\nU\n*END STEP\n")
    res = ccx.run(text, threads=threads, what="tube torsion verification")
    fe = float(res.find("displacements", "ROT").rows[0, 3])
    closed = moment_nmm * L / (VERO.shear_mpa * 2.0 * math.pi * R**3 * t)
    return _case("tube_torsion", fe, closed, t0, engine_seconds=res.seconds, unit="rad")


def hinge_strip_fold(width_mm: float = 3.0, thickness_mm: float = 1.0, length_mm: float = 20.0,
                     moment_nmm: float = 0.01, *, n: tuple[int, int, int] = (24, 1, 8), threads: int = 1) -> dict:
    """One Agilus30 crease membrane (linear elastic, E = 1.16 MPa, nu = 0.49): width w across the
    crease (x), length L along it (y), thickness h (z).  The edge x = 0 is clamped (it sits under
    one rigid panel), the edge x = w is one ``*RIGID BODY`` (the other panel) whose ROT NODE
    takes a moment M about the crease direction y.

    Closed form: a beam of span w under an end moment is in pure bending, so its end rotation is
    ``theta = M w / (E' I)`` with ``I = L h^3 / 12`` exactly (no shear force, so no Timoshenko
    correction).  The modulus is the plane-strain ``E' = E / (1 - nu^2)`` because the panels hold
    both long edges straight, so the membrane cannot take its anticlastic (Poisson) curvature:
    away from the strip's two short ends (L = 20 mm >> w = 3 mm) it bends in plane strain.  The
    model is that interior: every node not in the rigid body has u_y = 0 and the rigid body has no
    y-translation and no rotation about x or z.  The remaining difference from the closed form is
    the panels' grip on the edges: pure bending would let each edge cross-section warp (the
    near-incompressible membrane thins on its tension side and thickens on its compression side,
    u_z ~ nu' kappa z^2 / 2), the rigid panels hold it flat, which stiffens a short span.  The FE
    rotation converges to about 3.5 % below the beam's at w / h = 3 (3.7 % on the default mesh,
    3.9 % at 24 x 4, 3.5 % at 48 x 8 elements)."""
    t0 = time.perf_counter()
    w, L, h = width_mm, length_mm, thickness_mm
    xyz, conn, ijk = hex20_grid(n, lambda u, v, z: (u * w, v * L, z * h))
    clamp = np.flatnonzero(ijk[:, 0] == 0) + 1
    edge = np.flatnonzero(ijk[:, 0] == 2 * n[0]) + 1
    interior = np.flatnonzero((ijk[:, 0] > 0) & (ijk[:, 0] < 2 * n[0])) + 1
    ref, rot = len(xyz) + 1, len(xyz) + 2
    text = ("*HEADING\nhinge strip fold\n" + deck.nodes(xyz) + deck.nodes(np.array([[w, L / 2, 0], [w, L / 2, 0]]), first=ref)
            + deck.elements("C3D20R", "HINGE", conn) + deck.nset("CLAMP", clamp) + deck.nset("EDGE", edge)
            + deck.nset("INNER", interior) + deck.nset("ROT", [rot]) + AGILUS.deck()
            + f"*SOLID SECTION,ELSET=HINGE,MATERIAL={AGILUS.name}\n"
            + f"*RIGID BODY,NSET=EDGE,REF NODE={ref},ROT NODE={rot}\n"
            + f"*STEP\n*STATIC\n*BOUNDARY\nCLAMP,1,3,0.\nINNER,2,2,0.\n{ref},2,2,0.\n{rot},1,1,0.\n{rot},3,3,0.\n"
            + f"*CLOAD\n{rot},2,{moment_nmm:.9g}\n*NODE PRINT,NSET=ROT\nU\n*END STEP\n")
    res = ccx.run(text, threads=threads, what="hinge strip verification")
    fe = abs(float(res.find("displacements", "ROT").rows[0, 2]))
    e_plane = AGILUS.young_mpa / (1.0 - AGILUS.poisson**2)
    closed = moment_nmm * w / (e_plane * L * h**3 / 12.0)
    return _case("hinge_strip_fold", fe, closed, t0, engine_seconds=res.seconds, unit="rad")


def lap_joint_force(force_n: float = 10.0, *, threads: int = 1) -> dict:
    """How the stiffness model reads what a closure fastener carries.  Two VeroWhitePlus strips
    (30 x 10 x 2 mm) overlap by 10 mm, the upper one on the lower; over a 6 x 6 mm patch in the
    overlap (the fastener's clamped ring) the lower strip's top-face nodes are tied to the upper
    strip's coincident bottom-face nodes by *EQUATION (all three translations), as
    fabrication/stiffness/model.py ties a fastener.  The lower strip's far end is clamped, a
    force P along the strips pulls the upper strip's far end.  All of P passes through the tie,
    so the summed nodal forces of the tied nodes on one side (``*NODE PRINT ... TOTALS=ONLY``, RF)
    must equal P: that sum is the fastener force the stiffness stage checks."""
    t0 = time.perf_counter()
    L, b, h, lap = 30.0, 10.0, 2.0, 10.0
    n = (30, 5, 2)
    lo_xyz, lo_conn, lo_ijk = hex20_grid(n, lambda u, v, w: (u * L, v * b, w * h))
    up_xyz, up_conn, up_ijk = hex20_grid(n, lambda u, v, w: (L - lap + u * L, v * b, h + w * h))
    off = len(lo_xyz)
    xyz = np.vstack([lo_xyz, up_xyz])
    patch_x = (L - lap / 2 - 3.0, L - lap / 2 + 3.0)
    patch_y = (b / 2 - 3.0, b / 2 + 3.0)

    def in_patch(p):
        return (p[:, 0] >= patch_x[0] - 1e-9) & (p[:, 0] <= patch_x[1] + 1e-9) & \
            (p[:, 1] >= patch_y[0] - 1e-9) & (p[:, 1] <= patch_y[1] + 1e-9)

    lower = np.flatnonzero((lo_ijk[:, 2] == 2 * n[2]) & in_patch(lo_xyz))
    upper_all = np.flatnonzero((up_ijk[:, 2] == 0) & in_patch(up_xyz))
    d = np.linalg.norm(lo_xyz[lower][:, None, :] - up_xyz[upper_all][None, :, :], axis=2)
    j = d.argmin(axis=1)
    assert np.all(d[np.arange(len(lower)), j] < 1e-9)
    upper = upper_all[j] + off
    clamp = np.flatnonzero(lo_ijk[:, 0] == 0) + 1
    tip = np.flatnonzero(up_ijk[:, 0] == 2 * n[0]) + off + 1
    eq = ["*EQUATION"] + [f"2\n{a + 1},{k},1.,{c + 1},{k},-1." for a, c in zip(lower, upper) for k in (1, 2, 3)]
    text = ("*HEADING\nlap joint\n" + deck.nodes(xyz) + deck.elements("C3D20R", "LOWER", lo_conn)
            + deck.elements("C3D20R", "UPPER", up_conn + off, first=len(lo_conn) + 1)
            + deck.nset("CLAMP", clamp) + deck.nset("TIP", tip) + deck.nset("TIED", lower + 1) + VERO.deck()
            + f"*SOLID SECTION,ELSET=LOWER,MATERIAL={VERO.name}\n*SOLID SECTION,ELSET=UPPER,MATERIAL={VERO.name}\n"
            + "\n".join(eq) + "\n*STEP\n*STATIC\n*BOUNDARY\nCLAMP,1,3,0.\n*CLOAD\n"
            + "".join(f"{i},1,{force_n / len(tip):.9g}\n" for i in tip)
            + "*NODE PRINT,NSET=TIED,TOTALS=ONLY\nRF\n*END STEP\n")
    res = ccx.run(text, threads=threads, what="lap joint verification")
    f = res.find("total force", "TIED").rows[0, :3]
    return _case("lap_joint_force", float(np.linalg.norm(f)), force_n, t0, engine_seconds=res.seconds, unit="N",
                 off_axis_n=float(np.linalg.norm(f[1:])))


def cantilever_on_stop(length_mm: float = 60.0, width_mm: float = 10.0, thickness_mm: float = 2.0,
                       force_n: float = 1.0, clearance_share: float = 0.5, *, n: tuple[int, int, int] = (30, 2, 2),
                       threads: int = 1) -> dict:
    """The fold stops' contact (mechanics/fe/contact.py) on a beam that lands on a support: the
    strip of :func:`cantilever_strip`, its tip's bottom-edge nodes each over a fixed stop
    ``clearance_share`` of the free Euler-Bernoulli tip deflection below, the force P on the tip's
    other nodes.  Once the tip lands, the stops carry ``R = P - 3 E I c / L^3`` (the force that
    the beam's own tip stiffness does not take at deflection c); the summed contact force against
    that.  ``extra``: the rounds the active set took and the tip's deflection (it must be c)."""
    from mechanics.fe import contact

    t0 = time.perf_counter()
    L, b, h = length_mm, width_mm, thickness_mm
    xyz, conn, ijk = hex20_grid(n, lambda u, v, w: (u * L, v * b, w * h))
    clamp = np.flatnonzero(ijk[:, 0] == 0) + 1
    tip = np.flatnonzero(ijk[:, 0] == 2 * n[0])
    on_stop = tip[ijk[tip, 2] == 0]
    loaded = tip[ijk[tip, 2] != 0] + 1
    k_closed = 3.0 * VERO.young_mpa * (b * h**3 / 12.0) / L**3
    c = clearance_share * abs(force_n) / k_closed
    anchors = len(xyz) + np.arange(len(on_stop))
    xyz_all = np.vstack([xyz, xyz[on_stop] - [0.0, 0.0, c]])
    stops = contact.Stops(on_stop.astype(np.int64), anchors.astype(np.int64), np.tile([0.0, 0.0, -1.0], (len(on_stop), 1)),
                          np.full(len(on_stop), c))
    model = ("*HEADING\ncantilever on a stop\n" + deck.nodes(xyz_all) + deck.elements("C3D20R", "STRIP", conn)
             + deck.nset("CLAMP", clamp) + deck.nset("ANCHOR", anchors + 1) + VERO.deck()
             + f"*SOLID SECTION,ELSET=STRIP,MATERIAL={VERO.name}\n*BOUNDARY\nCLAMP,1,3,0.\nANCHOR,1,3,0.\n")
    step = ("*STEP\n*STATIC\n*CLOAD\n" + "".join(f"{i},3,{-force_n / len(loaded):.9g}\n" for i in loaded)
            + "*END STEP\n")
    settled = contact.solve(model, step, stops, len(xyz_all) + 1, job="stop", timeout_s=120.0,
                            what="cantilever-on-stop verification", threads=threads)
    tip_z = float(np.mean(settled.result.find("displacements", "NSTOPA").rows[:, 3]))
    return _case("cantilever_on_stop", float(settled.force_n.sum()), force_n - k_closed * c, t0,
                 engine_seconds=settled.result.seconds, unit="N", rounds=settled.rounds,
                 tip_deflection_mm=-tip_z, clearance_mm=c, active=int(settled.active.sum()))


CASES = [cantilever_strip, tube_torsion, hinge_strip_fold, lap_joint_force, cantilever_on_stop]


def run_all(threads: int = 1) -> list[dict]:
    """Every verification case, in :data:`CASES` order."""
    return [case(threads=threads) for case in CASES]
