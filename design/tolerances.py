"""Numerical tolerances of the design package, in one place."""

from pipeline.config import HEIGHT_MATCH_MM  # noqa: F401  (re-exported: design.ellipse_set)

# -- envelope (Eq. 10b read as "the polygon envelopes its ellipse") ---------
# Every gap between consecutive tangent eccentric angles lies in
# [GAP_MIN_RAD, pi - GAP_MARGIN_RAD]: a gap of pi puts a vertex at infinity,
# a gap <= 0 turns the polygon inside out.
GAP_MIN_RAD = 1e-3
GAP_MARGIN_RAD = 1e-2
# The optimiser's local model keeps each step inside a slightly smaller set
# (a stiff hinge on the linear gap constraints), so that iterates slide along
# the bound where the optimum lies on it (two tangent points merging) instead
# of having their steps refused until the damping stalls.
GAP_MODEL_MIN_RAD = 2e-3
GAP_MODEL_MARGIN_RAD = 2e-2
GAP_MODEL_WEIGHT = 1e5
GAP_REACH_RAD = 0.5        # gaps within this of a bound enter the model (a step rarely moves a gap further)

# -- optimiser (design.optimize) ---------------------------------------------
# Constraint violations enter the least-squares cost multiplied by PENALTY * w
# (w = the config's weights; w1 per mm, w2 per degree) next to the relative
# area excess.  A moderate penalty keeps the area term in play on the way to
# feasibility (a large one drives the iterates to feasible but larger polygons
# first, then crawls along the constraints).  Where the constraints can be met,
# the result violates them by thousandths of a degree (bench/bench_design.py).
PENALTY = 1.0
SOLVER_FTOL = 1e-2         # stop when an accepted step lowers the cost by less than this share (and predicts no more)
SOLVER_XTOL_RAD = 1e-9     # ... or the step is shorter than this (max over phi)
SOLVER_GTOL = 1e-12        # ... or the cost is this small
LM_LAMBDA0 = 0.1           # initial Levenberg-Marquardt damping (relative to max diag of the area Hessian)
LM_LAMBDA_MAX = 1e12       # give up (converged to a non-improvable point) beyond this damping
LM_STALL_FACTOR = 1e4      # a model step that gains nothing even with this much more damping: converged
# Another initial guess is tried (up to DesignOptions.starts) while the best
# result still exceeds tol_F or falls short of tol_L by more than these.
START_AGAIN_DEG = 0.25
START_AGAIN_MM = 0.25
MAX_INNER = 6              # semi-smooth Newton steps (active-set changes) per model solve
LENGTH_REACH = 1.5         # sides shorter than this times tol_L are linearised; longer ones cannot reach it in a step

# -- geometry ------------------------------------------------------------------
SIN_MIN = 1e-12            # guards 1/sin(alpha) in angle gradients of degenerate triangles
# HEIGHT_MATCH_MM (a requested cut height matches a height of E within this) is defined once,
# in pipeline.config (the config check needs it below design), and imported at the top.

# -- flat development (design.unfold) -----------------------------------------
FLAT_MAX_STRAIN_TARGET = 0.01   # flat vs folded edge lengths of the development agree within 1 %
FLAT_SLP_ITERATIONS = 20        # minimax polish of the development (sequential LP steps)
FLAT_SLP_RADIUS_MM = 2.0        # its initial trust region (max vertex move per step)

# -- realised folded form (design.realise) --------------------------------------
# The FOLD file's folded form is the folded state nearest to the design whose
# development needs at most FLAT_STRAIN_BUDGET edge strain (half the target,
# so the penalised solution stays well inside it).
FLAT_STRAIN_BUDGET = 0.005
# The penalty leaves the strain a few 1e-6 beyond the bound it is given, so the solver is
# given a bound 1 % tighter: the written FOLD file then keeps FLAT_STRAIN_BUDGET itself.
REALISE_BUDGET_MARGIN = 0.01
REALISE_PENALTIES = (1e2, 1e3, 1e4)   # weight of the strain beyond the budget (per unit strain) vs 1 mm deviation
REALISE_MAX_NFEV = 100                # least-squares evaluations per penalty step
FOLD_DEVIATION_WARN_MM = 1.0         # the design stage warns when the realised form moves further than this
REALISE_GAUGE_WEIGHT = 1e-6           # keeps the flat sheet's rigid motion fixed (per mm)

# -- crease assignment (design.unfold) ------------------------------------------
# Each crease is assigned the sense in which the realised folded form folds it
# (valley where its signed fold angle is > 0).  A crease bent by less than this
# is written flat ('F', fold angle 0): its sense is below what the file's
# 4-decimal fold angle can state (the written coordinates, rounded to 1e-6 mm
# over edges of >= 10 mm, resolve ~1e-5 deg), and a paper fold cannot show it.
FLAT_CREASE_TOL_DEG = 1e-3

# -- reading the FOLD file (design.fold_file) ---------------------------------------------
COINCIDENT_MM = 1e-3            # folded vertices closer than this are the same point (seam / overlap)
MIN_FACE_AREA_MM2 = 1e-6        # a flat face with less signed area is degenerate or clockwise

# -- fit to the arm (design.fit) ------------------------------------------------------
# The refinement of the realised folded form against the arm cloud (design.fit.refine_to_arm)
# pushes the panels out until no fitted arm point lies outside the inner face: gap >= FIT_FLOOR_MM.
# It fits the means of the body points on a FIT_VOXEL_MM grid (a reconstructed cloud's scatter
# averages out there); what is left of the raw points beyond the inner face is measured and must
# stay below design.max_protrusion_mm (0.25 mm on the bundled arm's reconstruction).
FIT_FLOOR_MM = 0.0
FIT_VOXEL_MM = 1.0
FIT_REACH_MM = 3.0            # only points within this of the floor on the realised form can reach it
FIT_BAND_MM = 1.0             # points closer than this to the floor enter the least-squares rows ...
FIT_ROWS_PER_FACE = 24        # ... at most this many per face, the deepest (the plane of a face moves
                              # nearly rigidly in a step, so its deepest points are the binding ones)
FIT_WEIGHT = 1e2              # weight of a point below the floor, per mm, against 1 mm of deviation
FIT_STRAIN_WEIGHT = 1e4       # weight of the edge strain beyond the budget there (per unit strain)
FIT_BUDGET_MARGIN = 0.03      # ... given a bound 3 % inside the budget: the penalty overshoots it by
                              # ~2 % with the fit rows pulling (the written form keeps the budget)
FIT_MAX_NFEV = 50             # least-squares evaluations per outer step
FIT_OUTER_STEPS = 6           # outer steps (nearest faces and active points recomputed) at most
FIT_FLOOR_TOL_MM = 0.02       # converged when no fitted point lies more than this below the floor
FIT_MEAN_TOL_MM = 0.4         # the clearance offset is settled when the mean gap is this close to it
FIT_ESTIMATE_STRIDE = 8       # the first offset's estimate of the mean gap uses every 8th fitted point
FIT_BUILDS = 3                # designs built (offset, optimise, develop, refine) at most per fit
CLEARANCE_REACH_MM = 1.0      # a design passes the sweep's fit filter when its mean gap can come
                              # within this of design.clearance_mm (the acceptance tolerance)
