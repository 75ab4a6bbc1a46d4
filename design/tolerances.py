"""Numerical tolerances of the design package, in one place."""


# -- envelope (Eq. 10b read as "the polygon envelopes its ellipse") ---------
# Every gap between consecutive tangent eccentric angles lies in
# [GAP_MIN_RAD, pi - GAP_MARGIN_RAD]: a gap of pi puts a vertex at infinity,
# a gap <= 0 turns the polygon inside out.
GAP_MIN_RAD = 1e-3
GAP_MARGIN_RAD = 1e-2

# -- optimiser (design.optimize) ---------------------------------------------
# Constraint violations enter the least-squares cost multiplied by PENALTY * w
# (w = the config's weights; w1 per mm, w2 per degree) next to the relative
# area excess.  A moderate penalty keeps the area term in play on the way to
# feasibility (a large one drives the iterates to feasible but larger polygons
# first, then crawls along the constraints).  Where the constraints can be met,
# the result violates them by thousandths of a degree (bench/bench_design.py).
PENALTY = 1.0
SOLVER_FTOL = 2e-3         # stop when an accepted step lowers the cost by less than this share (and predicts no more)
SOLVER_XTOL_RAD = 1e-9     # ... or the step is shorter than this (max over phi)
SOLVER_GTOL = 1e-12        # ... or the cost is this small
LM_LAMBDA0 = 0.1           # initial Levenberg-Marquardt damping (relative to max diag of the area Hessian)
LM_LAMBDA_MAX = 1e12       # give up (converged to a non-improvable point) beyond this damping
LM_STALL_FACTOR = 1e4      # a model step that gains nothing even with this much more damping: converged
MAX_INNER = 6              # semi-smooth Newton steps (active-set changes) per model solve
LENGTH_REACH = 1.5         # sides shorter than this times tol_L are linearised; longer ones cannot reach it in a step

# -- geometry ------------------------------------------------------------------
SIN_MIN = 1e-12            # guards 1/sin(alpha) in angle gradients of degenerate triangles
HEIGHT_MATCH_MM = 1e-3     # a requested cut height matches a height of E within this

# -- flat development (design.unfold) -----------------------------------------
FLAT_MAX_STRAIN_TARGET = 0.01   # the target: flat vs folded edge lengths within 1 %
FLAT_SLP_ITERATIONS = 20        # minimax polish of the development (sequential LP steps)
FLAT_SLP_RADIUS_MM = 2.0        # its initial trust region (max vertex move per step)
