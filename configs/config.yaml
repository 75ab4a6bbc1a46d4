# Default case: the bundled synthetic arm.  A case needs only the photos (or a scan) and, for
# photos, the printed board: the crop (base, fingers and thumb planes), the ellipse range and the
# cut heights come from the landmarks found on the cloud (results/{case}/landmarks.json,
# docs/landmarks.md).  Every other key takes its default; set one to override it (for example
# `crop: {base_mm: 40}` or `ellipses: {from_mm: 30, to_mm: 250}`).  Every key is documented in
# docs/config.md and validated against workflow/schemas/config.schema.yaml.
case: synthetic_arm                    # outputs in results/{case}/, logs in logs/{case}/
input:
  photos: data/synthetic_arm/images    # a folder of JPEG/PNG photos (or scan: a PLY/OBJ/STL file)
board: {dictionary: DICT_5X5_100, squares_x: 7, squares_y: 5, square_mm: 40, marker_mm: 30}
