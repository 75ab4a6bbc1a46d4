"""Every threshold of the reconstruction stages, in one place.

Units are in the names: ``_MM`` millimetres (world frame), ``_PX`` pixels of
the working images (longest side ``input.max_image_size_px``), ``_DEG``
degrees, ``_REL`` dimensionless ratios.  Values were chosen from the geometry
of the task (a forearm of 200-350 mm on an A4/A3 board, seen from 300-700 mm)
and not tuned to the bundled synthetic set.
"""

# --- photos ---------------------------------------------------------------
PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png")
MIN_PHOTOS = 3                     # usable photos needed to try SfM at all
MIN_REGISTERED_IMAGES = 3          # absolute floor of registered images
MIN_REGISTERED_FRACTION = 0.5      # registered / usable photos below this -> error
EXHAUSTIVE_MAX_IMAGES = 60         # matcher "auto": exhaustive up to this many images
SEQUENTIAL_OVERLAP = 10            # matcher "sequential": neighbours per image (quadratic overlap on)
BOARD_PAIR_NEIGHBOURS = 10         # matcher "board": nearest views (by board pose) matched per image
BOARD_PAIRS_MIN_IMAGES = 16        # matcher "auto": below this many photos exhaustive is cheap enough
SIFT_FIRST_OCTAVE = 0              # 0: no 2x upsampling; 4x cheaper, enough features at <= 1024 px
DEFAULT_FOCAL_FACTOR = 1.2         # focal prior = factor * longest side when neither EXIF nor config gives one
FULL_FRAME_DIAGONAL_MM = 43.27     # 35 mm film diagonal (COLMAP's constant): EXIF FocalLengthIn35mmFilm refers to it

# --- board alignment ------------------------------------------------------
MIN_CHARUCO_CORNERS_PER_IMAGE = 4  # fewer corners in one image: the view does not "see the board"
MIN_CORNER_VIEWS = 2               # a corner must be seen by this many registered images
MAX_CORNER_REPROJ_PX = 2.0         # triangulated corner: max reprojection error in any view
MIN_CORNER_TRIANGULATION_DEG = 2.0 # widest ray angle of a corner's views
MIN_ALIGNMENT_CORNERS = 6          # corners needed for a well-posed similarity
ALIGNMENT_OUTLIER_FACTOR = 4.0     # robust refit: drop corners beyond factor * median residual ...
ALIGNMENT_OUTLIER_FLOOR_MM = 1.0   # ... but never below this distance
MIN_ALIGNMENT_INLIER_REL = 0.7     # share of triangulated corners the board fit must explain

# --- CPU multi-view stereo --------------------------------------------------
STEREO_MIN_ANGLE_DEG = 4.0         # partner views: triangulation angle window (median over shared points)
STEREO_MAX_ANGLE_DEG = 30.0
STEREO_BEST_ANGLE_DEG = 12.0       # preferred angle: accuracy vs. matching difficulty
STEREO_MIN_SHARED_POINTS = 30      # sparse points two views must share to be paired
DISPARITY_MARGIN_REL = 0.15        # widen the sparse-point disparity range by this share (each side)
DISPARITY_MARGIN_PX = 8
MAX_NUM_DISPARITIES = 256
DEPTH_CONSISTENCY_REL = 0.004      # |depth_k(x) - z_k(X)| / z_k(X) for a view to confirm a pixel
REPROJ_CONSISTENCY_PX = 1.0        # forward-backward reprojection check in pixels
MIN_CONSISTENT_VIEWS = 2           # other views that must confirm a depth (geometric consistency)
CONSISTENCY_VIEWS = 6              # views checked against each reference view
FUSION_VOXEL_MM = 0.4              # fused points closer than this are merged
BOARD_BAND_MM = 5.0                # photos: points up to this height are board/table ...
BOARD_SAMPLE_FACTOR = 4            # ... sampled this much more sparsely ...
BOARD_VOXEL_MM = 2.0               # ... and merged on this coarser grid (only the plane fit needs them)
ROI_BOARD_FACTOR = 1.5             # region of interest: sparse points over 1.5x the board's half size ...
ROI_PAD_MM = 15.0                  # ... padded by this ...
ROI_BELOW_MM = 5.0                 # ... reaching down to z = -5 mm (a strip of board around the arm)
ROI_MIN_POINTS = 50                # fewer sparse points on the board: use the whole scene

# --- scan import ----------------------------------------------------------
SCAN_SUFFIXES = (".ply", ".obj", ".stl")
SCAN_MIN_EXTENT_MM = 50.0          # bounding-box diagonal of a plausible forearm scan
SCAN_MAX_EXTENT_MM = 3000.0
SCAN_MIN_POINTS = 100
SCAN_SAMPLES_PER_MM2 = 4.0         # mesh sampling density (0.5 mm spacing)
SCAN_MAX_SAMPLES = 400_000

# --- cleaning -------------------------------------------------------------
PLANE_DISTANCE_MM = 1.5            # RANSAC inlier distance of the board/table plane
PLANE_MARGIN_MM = 4.0              # also remove points up to this height above the plane
PLANE_MIN_INLIER_REL = 0.01        # a plane must hold this share of the points to count as the table ...
PLANE_MIN_INLIERS = 200            # ... and at least this many
PLANE_SAMPLE_LOW_REL = 0.05        # RANSAC hypotheses come from the lowest 5 % of the points
PLANE_MIN_SPREAD = 1.5             # the support's extent (area) vs. the arm's cross-section just above it
PLANE_MAX_TILT_DEG = 20.0          # photos: the board plane must be near z = 0 ...
PLANE_MAX_OFFSET_MM = 10.0         # ... within this height
OUTLIER_NEIGHBOURS = 20            # statistical outlier removal
OUTLIER_STD_RATIO = 2.5
CLUSTER_VOXEL_MM = 2.0             # DBSCAN runs on a voxel grid of this size
CLUSTER_EPS_MM = 6.0
CLUSTER_MIN_POINTS = 5

# --- ellipse fit (reconstruction.ellipse_fit) -------------------------------
FOOT_MAX_ITER = 40            # Newton steps for the foot point; typically 3-6 are used
FOOT_REL_TOL = 1e-13          # relative step of Eberly's sigma at which a foot point is converged
FOOT_AXIS_FLOOR = 1e-12       # |u| floor (relative to the minor semi-axis): avoids the on-axis special case
LM_MAX_ITER = 100             # Levenberg-Marquardt iterations per start
LM_LAMBDA0 = 1e-4             # initial Marquardt damping (relative to diag(J^T W J))
LM_LAMBDA_UP = 8.0            # damping factor after a rejected step
LM_LAMBDA_DOWN = 0.1          # ... and after an accepted one (the start is good: trust Gauss-Newton)
LM_LAMBDA_MIN = 1e-12
LM_LAMBDA_MAX = 1e10          # damping at which no decrease is possible any more: converged
LM_COST_RTOL = 1e-10          # relative cost decrease below which the fit is converged
LM_STEP_TOL_MM = 1e-5         # parameter step (mm; theta counted as theta * a) below which converged
ROBUST_SCALE_MM = 1.0         # Cauchy loss scale: residuals well below it count as least squares
START_SCALE_FACTOR = 3.0      # first-pass scale = this x median |d| at the start, when above ROBUST_SCALE_MM
ENCLOSE_WEIGHT = 10.0         # weight of points outside the ellipse when ``enclose`` is on
OUTSIDE_TOL_MM = 1e-3         # a point counts as outside when its signed distance exceeds this
MIN_SEMI_AXIS_MM = 1e-3       # lower box bound of a, b during the fit (Eq. 3 says 0; keeps R^-1 finite)
MIN_VALID_SEMI_AXIS_MM = 1.0  # a fit with a smaller minor semi-axis is degenerate and rejected
BOUND_TOL_MM = 1e-6           # a parameter this close to an Eq. 3 bound is "at the bound"
MAX_FIT_POINTS = 400          # slices are fitted on an evenly strided subset of at most this many points, ...
POLISH_MAX_POINTS = 2500      # ... polished on at most this many, and their statistics use all points
POLISH_MAX_ITER = 2           # at most this many LM steps of that polish (it starts next to the optimum) ...
POLISH_STEP_TOL_MM = 1e-3     # ... and a slice stops polishing once a step moves it less than this
CIRCLE_ELONGATION = 0.01      # the circle start is made 1 % elliptic along the principal axis (theta identifiable)
