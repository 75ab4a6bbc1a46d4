"""Photos or scan -> metric point cloud -> cropped arm -> ellipse stack E.

Modules
-------
inputs              package: the input kinds, one module each (photos, mesh, point_cloud)
photos              photo intake: list, validate, orient, downscale, focal-length prior
board               ChArUco board definitions (shared with the synthetic generator)
board_print         the config's board as a 1:1 SVG for printing, with a check length
board_pairs         image pairs to match, guided by the board
sfm                 structure from motion with pycolmap: features, matching, incremental mapping
board_alignment     metric scale and world frame from the board
similarity          similarity transforms: Umeyama's closed form and a robust refit
stereo_pairs        views, stereo partners and pair rectification for the CPU stereo
dense_cpu           CPU multi-view stereo on OpenCV (StereoSGBM, consistency, fusion)
dense_cuda          dense cloud with COLMAP's PatchMatch (pycolmap built with CUDA)
scan_import         a PLY/OBJ/STL scan -> points in world mm
reconstruct         the ``reconstruct`` stage: photos or a scan -> metric point cloud
clean               board/table plane, statistical outliers and detached clusters removed
landmarks           automatic base, wrist, thumb and fingers, and from them the crop and ellipse range
landmark_figures    the landmarks figure
crop                cropping by the base height and up to three planes, and its figure
ellipse_fit         geometric (orthogonal-distance) ellipse fitting of slices, batched (Eq. 3-4)
ellipses            the ellipse set E: slice the cropped cloud, one ellipse per height
ellipse_figures     figures of E: cuts at several heights and a 3-D stack view
anthropometry       is E the size of a human forearm? (a guard against a wrongly scaled cloud)
size_report         the scale and size check of ellipses.json in words
accuracy            accuracy of a cloud against a ground-truth mesh (bench and tests)
options             option dataclasses of the reconstruct and crop stages
tolerances          every threshold of the reconstruction stages
cli_reconstruct, cli_landmarks, cli_crop, cli_ellipses   ``orthosis reconstruct|landmarks|crop|ellipses``
synthetic           package: the synthetic forearm-on-a-board dataset (analytic arm, ground truth, photos)
"""
