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
