r"""The folded print on the arm as a CalculiX model, and what it says about the wrist.

Geometry: the mesh of fabrication/stiffness/mesh.py (quadratic wedges, C3D15), panels
VeroWhitePlus, membrane and creases Agilus30 (mechanics/fe/materials.py), in the folded pose.
The closure as fastened: at each closure hole pair, the overlap panel's inner face is tied to the
outer face of the panel under it over a ring of the hole's diameter plus ``FASTENER_RING_MM``
(a Chicago screw or rivet clamps the two rigid layers; *EQUATION ties of the three translations).
Fold stops (``fold_stops``): across every valley crease whose walls are bevelled to meet at the
design angle, facing top corners of the two panels form a contact pair; each closes once the
printed corners' clearance (their distance in the folded pose, bevel included) is used up, and
then the walls bear in compression only.  The contact is solved under small displacements by an
active set of linear CalculiX solves (mechanics/fe/contact.py: CalculiX's own gap elements need a
geometrically nonlinear step, which meets the membrane's buckling limit point before the test
moment), at the hand's weight and at the test moment, since a stop that closes makes the
response piecewise linear.

Loads, as a wrist robot tests an orthosis (Seegmiller et al. 2016, J Rehabil Res Dev 53(6)):
the forearm end held (the inner-face nodes within ``held_length_mm`` of the proximal end, all
translations fixed) and a pure moment on the hand end (the inner-face nodes within
``held_length_mm`` of the distal end, made one rigid body whose rotation is read back).  The
moment axes come from the arm: the long axis from the first to the last ellipse centre, the
radial-ulnar axis from the distal ellipse's major axis (towards the thumb where the crop found
one), and the dorsal-palmar axis across both; ``hand`` (right or left) decides which sense is
flexion.  Without stops the model is linear: one solve per load case, the opposite sense its
mirror, and the rotation under the hand's weight in proportion.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from fabrication.stiffness.mesh import FlatMesh
from mechanics.fe import ccx, contact, deck
from mechanics.fe.materials import Elastic

FASTENER_RING_MM = 2.5     # the ring of a fastener's head/washer beyond the hole's edge
STOP_PAIR_SPACING_MM = 1.5 # gap elements about this far apart along a valley crease

CASES = ("flexion", "extension", "radial", "ulnar", "pronation", "supination")


@dataclass
class Model3D:
    """The folded 3D mesh: xyz (N, 3) world mm, flat (N, 3) pattern-frame mm (z: height in the
    sheet), wedges (M, 15) 0-based, material (M,) 0 rigid / 1 compliant, crease (M,) bool (element
    in a crease, not under a panel), layer (M,) int, node2d (N,) the flat-mesh node each came from."""

    xyz: np.ndarray
    flat: np.ndarray
    wedges: np.ndarray
    material: np.ndarray
    crease: np.ndarray
    layer: np.ndarray
    node2d: np.ndarray
    top_z: float


def extrude(mesh: FlatMesh, layers: list[tuple[float, float, bool, bool]]) -> tuple[np.ndarray, np.ndarray, list]:
    """Wedges through ``layers`` [(z0, z1, on_panels, on_creases)]: returns (flat points (N, 3),
    node2d (N,), [(layer, wedges (m, 15), element mask (M,) of the 2D triangles used)])."""
    n2 = len(mesh.xy)
    corner = np.zeros(n2, dtype=bool)
    corner[mesh.tri[:, :3].ravel()] = True
    key_to_id: dict[tuple[int, int], int] = {}
    pts: list[tuple[float, float, float]] = []
    src: list[int] = []
    plane_ids: dict[float, np.ndarray] = {}

    def plane(z: float, used: np.ndarray) -> np.ndarray:
        ids = plane_ids.setdefault(z, np.full(n2, -1, dtype=np.int64))
        need = np.flatnonzero(used & (ids < 0))
        ids[need] = np.arange(len(src), len(src) + len(need))
        src.extend(need.tolist())
        pts.extend((float(mesh.xy[i, 0]), float(mesh.xy[i, 1]), z) for i in need)
        return ids

    out = []
    for k, (z0, z1, on_panels, on_creases) in enumerate(layers):
        sel = (mesh.panel & on_panels) | (~mesh.panel & on_creases)
        if not sel.any():
            continue
        tri = mesh.tri[sel]
        used_all = np.zeros(n2, dtype=bool)
        used_all[tri.ravel()] = True
        used_corner = np.zeros(n2, dtype=bool)
        used_corner[tri[:, :3].ravel()] = True
        b = plane(round(z0, 9), used_all)
        tp = plane(round(z1, 9), used_all)
        mid = plane(round(0.5 * (z0 + z1), 9), used_corner)
        c, m = tri[:, :3], tri[:, 3:]
        wedges = np.column_stack([b[c], tp[c], b[m], tp[m], mid[c]])
        out.append((k, wedges, sel))
    del key_to_id, corner
    xyz = np.asarray(pts, dtype=np.float64)
    return xyz, np.asarray(src, dtype=np.int64), out


@dataclass
class LoadFrame:
    """Arm axes (world, unit): long (towards the hand), radial (towards the thumb), dorsal; the
    side sign s (+1 right hand, -1 left) and the axial extent of the orthosis (mm)."""

    long: np.ndarray
    radial: np.ndarray
    dorsal: np.ndarray
    side: float
    origin: np.ndarray

    def moment_axis(self, case: str) -> np.ndarray:
        """Unit rotation vector of the hand for a load case (right-hand rule)."""
        s = self.side
        return {"flexion": s * self.radial, "extension": -s * self.radial,
                "radial": np.cross(self.long, self.radial), "ulnar": -np.cross(self.long, self.radial),
                "pronation": -s * self.long, "supination": s * self.long}[case]


def load_frame(ellipses: list[dict], thumb_point_mm, hand: str) -> LoadFrame:
    """The arm's axes from the ellipse stack (world mm) and, when known, a point on the thumb."""
    c = np.array([e["center_mm"] for e in ellipses], dtype=np.float64)
    long = c[-1] - c[0]
    long /= np.linalg.norm(long)
    th = float(ellipses[-1]["theta_rad"])
    major = np.array([np.cos(th), np.sin(th), 0.0])
    radial = major - long * float(major @ long)
    radial /= np.linalg.norm(radial)
    if thumb_point_mm is not None:
        if float((np.asarray(thumb_point_mm, dtype=np.float64) - c[-1]) @ radial) < 0:
            radial = -radial
    s = 1.0 if hand == "right" else -1.0
    palmar = -s * np.cross(long, radial)
    return LoadFrame(long, radial, -palmar, s, c[0])


def _material_deck(rigid: Elastic, compliant: Elastic, sets: dict[str, str]) -> str:
    out = rigid.deck() + compliant.deck()
    for elset, mat in sets.items():
        out += f"*SOLID SECTION,ELSET={elset},MATERIAL={mat}\n"
    return out


@dataclass
class Assembled:
    """Everything a load case's deck needs: the fixed part (mesh, materials, sets, ties, gaps)
    and the node numbers of the load's reference and rotation nodes (1-based)."""

    text: str
    ref_node: int
    rot_node: int
    stop_pairs: int
    ties: int
    held_nodes: int
    hand_nodes: int
    fasteners: int = 0      # node sets NFA1.. (overlap side of each fastener), their forces printed
    stops: contact.Stops | None = None   # the fold stops' contact pairs (None or empty: a linear model)

    @property
    def unilateral(self) -> bool:
        """Whether fold stops make the response depend on the load's sense and size."""
        return self.stops is not None and len(self.stops) > 0


def assemble(model: Model3D, rigid: Elastic, compliant: Elastic, held: np.ndarray, hand: np.ndarray,
             ties: list[tuple[int, int]], stops: list[tuple[int, int, np.ndarray, float]],
             fasteners: list | None = None) -> Assembled:
    """The deck's model part.  held, hand: 0-based node indices; ties: 0-based node pairs whose
    translations are equal; stops: (node a, node b, unit direction a->b, clearance mm); fasteners:
    per closure feature (overlap-side nodes, mate-side nodes), whose overlap side becomes node set
    NFA<k> (1-based k): the sum of its nodal forces is the force its fastener transmits."""
    n = len(model.xyz)
    ref, rot = n + 1, n + 2
    centre = model.xyz[hand].mean(axis=0)
    parts = ["*HEADING\northosis stiffness (mm, N, MPa)\n", deck.nodes(model.xyz),
             f"*NODE\n{ref},{centre[0]:.9g},{centre[1]:.9g},{centre[2]:.9g}\n{rot},{centre[0]:.9g},{centre[1]:.9g},"
             f"{centre[2]:.9g}\n"]
    e = model.wedges + 1
    rigid_ids = np.flatnonzero(model.material == 0) + 1
    soft_ids = np.flatnonzero(model.material == 1) + 1
    parts.append(deck.elements("C3D15", "EALL", e))
    parts.append(deck.elset("ERIGID", rigid_ids))
    parts.append(deck.elset("ESOFT", soft_ids))
    crease_ids = np.flatnonzero(model.crease) + 1
    parts.append(deck.elset("ECREASE", crease_ids if len(crease_ids) else soft_ids[:1]))
    parts.append(_material_deck(rigid, compliant, {"ERIGID": rigid.name, "ESOFT": compliant.name}))
    parts.append(deck.nset("NHELD", held + 1))
    parts.append(deck.nset("NHAND", hand + 1))
    parts.append(f"*NSET,NSET=NREF\n{ref}\n*NSET,NSET=NROT\n{rot}\n*NSET,NSET=NMESH,GENERATE\n1,{n},1\n")
    for k, (a_nodes, _) in enumerate(fasteners or []):
        parts.append(deck.nset(f"NFA{k + 1}", np.asarray(a_nodes) + 1))
    parts.append(f"*RIGID BODY,NSET=NHAND,REF NODE={ref},ROT NODE={rot}\n")
    if ties:
        lines = ["*EQUATION"]
        for a, b in ties:
            for dof in (1, 2, 3):
                lines += ["2", f"{a + 1},{dof},1.,{b + 1},{dof},-1."]
        parts.append("\n".join(lines) + "\n")
    parts.append("*BOUNDARY\nNHELD,1,3\n")
    # a stop's node must carry no other constraint: its internal force is then the contact force
    other = {int(n) for p in ties for n in p} | {int(n) for n in held} | {int(n) for n in hand}
    pairs = contact.Stops.from_pairs(stops, other)
    return Assembled("".join(parts), ref, rot, len(pairs), len(ties), len(held), len(hand), len(fasteners or []),
                     pairs)


def step_deck(asm: Assembled, moment_nmm: np.ndarray) -> str:
    """One linear load case: the moment (3,) N·mm on the hand's rigid body; the rotation, the
    fasteners' forces, the displacements, crease strains and panel stresses printed."""
    loads = "".join(f"{asm.rot_node},{k + 1},{moment_nmm[k]:.9g}\n" for k in range(3) if abs(moment_nmm[k]) > 0)
    return ("*STEP\n*STATIC\n*CLOAD\n" + loads
            + "*NODE PRINT,NSET=NROT\nU\n"
            + "".join(f"*NODE PRINT,NSET=NFA{k + 1},TOTALS=ONLY,FREQUENCY=1000\nRF\n" for k in range(asm.fasteners))
            + "*NODE PRINT,NSET=NMESH,FREQUENCY=1000\nU\n"
            + "*EL PRINT,ELSET=ECREASE,FREQUENCY=1000\nE\n"
            + "*EL PRINT,ELSET=ERIGID,FREQUENCY=1000\nS\n"
            + "*END STEP\n")


def principal_max(e6: np.ndarray) -> np.ndarray:
    """(K,) largest principal value of symmetric tensors given as (K, 6) xx, yy, zz, xy, xz, yz
    (CalculiX prints tensor shear components, not engineering strains)."""
    t = np.zeros((len(e6), 3, 3))
    t[:, 0, 0], t[:, 1, 1], t[:, 2, 2] = e6[:, 0], e6[:, 1], e6[:, 2]
    t[:, 0, 1] = t[:, 1, 0] = e6[:, 3]
    t[:, 0, 2] = t[:, 2, 0] = e6[:, 4]
    t[:, 1, 2] = t[:, 2, 1] = e6[:, 5]
    return np.linalg.eigvalsh(t)[:, -1] if len(t) else np.zeros(0)


def von_mises(s6: np.ndarray) -> np.ndarray:
    sx, sy, sz, txy, txz, tyz = s6.T
    return np.sqrt(0.5 * ((sx - sy) ** 2 + (sy - sz) ** 2 + (sz - sx) ** 2) + 3.0 * (txy ** 2 + txz ** 2 + tyz ** 2))


def solve_one(asm: Assembled, frame: LoadFrame, case: str, moment_nm: float, probe_nm: float | None,
              timeout_s: float, job: str | None = None) -> dict:
    """One load case on one CalculiX process at a time: the moments solved (N·m) and the rotation
    about the moment's axis (rad) under each, the peak crease strain (largest principal), the peak
    panel von Mises stress (MPa), per-element strains and stresses and the displacements under
    the test moment.  With fold stops (``asm.unilateral``) the contact is settled at ``probe_nm``
    (the hand's weight) and at the test moment; without, one linear solve at the test moment."""
    axis = frame.moment_axis(case)
    what = f"stiffness model, {case}"
    ramp, rot, extra = [], [], {}
    if asm.unilateral:
        active, rounds, seconds = None, 0, 0.0
        for m in ([probe_nm] if probe_nm is not None and 0 < probe_nm < moment_nm else []) + [moment_nm]:
            st = contact.solve(asm.text, step_deck(asm, axis * m * 1000.0), asm.stops, asm.rot_node + 1,
                               job=job or case, timeout_s=timeout_s, what=what, active=active)
            active, rounds, seconds = st.active, rounds + st.rounds, seconds + st.result.seconds
            ramp.append(m)
            rot.append(float(st.result.find("displacements", "NROT").rows[0, 1:4] @ axis))
        res = st.result
        res.seconds = seconds
        extra = {"stops_bearing": int(st.active.sum()), "stop_force_max_n": float(st.force_n.max(initial=0.0)),
                 "stop_force_total_n": float(st.force_n.sum()), "contact_rounds": rounds}
    else:
        res = ccx.run(asm.text + step_deck(asm, axis * moment_nm * 1000.0), job=job or case, threads=1,
                      timeout_s=timeout_s, what=what)
        ramp.append(moment_nm)
        rot.append(float(res.find("displacements", "NROT").rows[0, 1:4] @ axis))
    strain_block, stress_block = res.find("strains", "ECREASE"), res.find("stresses", "ERIGID")
    eps = principal_max(strain_block.rows[:, 2:8])
    vm = von_mises(stress_block.rows[:, 2:8])
    u = res.find("displacements", "NMESH").rows
    n_mesh = asm.ref_node - 1
    disp = np.zeros((n_mesh, 3))
    ids = u[:, 0].astype(np.int64) - 1
    ok = ids < n_mesh
    disp[ids[ok]] = u[ok, 1:4]
    # the overlap side's nodal forces sum to the force the mate panel puts on it through the fastener
    fastener_n = np.array([res.find("total force", f"NFA{k + 1}").rows[0, :3] for k in range(asm.fasteners)]
                          ).reshape(-1, 3)
    return {"fastener_force_n": fastener_n, "moment_nm": ramp, "rotation_rad": rot,
            "displacement_mm": disp,
            "peak_crease_strain": float(eps.max(initial=0.0)), "max_panel_stress_mpa": float(vm.max(initial=0.0)),
            "seconds": res.seconds, "increments": len(ramp),
            "element_strain": eps, "strain_elements": strain_block.rows[:, 0].astype(np.int64),
            "panel_stress": vm, "stress_elements": stress_block.rows[:, 0].astype(np.int64), **extra}


def solve_many(jobs: list[tuple], frame: LoadFrame, threads: int, timeout_s: float) -> dict:
    """Run load cases of one or more models, ``threads`` CalculiX processes at a time, the largest
    models first.  jobs: [(key, asm, case, moment N·m, probe N·m or None)] (the probe: the hand's
    weight, solved too where fold stops make the response nonlinear); returns {key: {case: result}}."""
    order = sorted(range(len(jobs)), key=lambda k: -jobs[k][1].ref_node)
    out: dict = {}

    def run(k: int):
        key, asm, case, m, probe = jobs[k]
        return key, case, solve_one(asm, frame, case, m, probe, timeout_s, job=f"{key}_{case}")

    with ThreadPoolExecutor(max_workers=max(1, int(threads))) as pool:
        for key, case, r in pool.map(run, order):
            out.setdefault(key, {})[case] = r
    return out


def solve_cases(asm: Assembled, frame: LoadFrame, moments_nm: dict[str, float], probe_nm: float | None, threads: int,
                timeout_s: float, cases: tuple[str, ...] = CASES) -> dict[str, dict]:
    """Every load case of one model (solve_one each, ``threads`` at a time)."""
    jobs = [("model", asm, c, moments_nm[c], probe_nm) for c in cases]
    return solve_many(jobs, frame, threads, timeout_s)["model"]
