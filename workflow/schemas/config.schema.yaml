$schema: "https://json-schema.org/draft/2020-12/schema"
title: origami orthosis case configuration
description: >
  One case of the scan-to-print workflow.  Lengths are millimetres in the world
  frame (origin at the centre of the ChArUco chessboard, z out of the board).
type: object
additionalProperties: false
required: [case, input]
properties:
  case:
    type: string
    pattern: "^[A-Za-z0-9_-][A-Za-z0-9_.-]*$"
    maxLength: 100
    description: >
      name of the case; outputs go to results/{case}/ and logs to logs/{case}/.  One plain
      folder name: letters, digits, '_', '-' and '.', not starting with '.' (so '.', '..'
      and names with '/' are refused), at most 100 characters
  input:
    type: object
    additionalProperties: false
    properties:
      photos:
        type: [string, "null"]
        default: null
        description: folder of JPEG/PNG photos of the arm on the board
      scan:
        type: [string, "null"]
        default: null
        description: a PLY/OBJ/STL point cloud or mesh used instead of photos
      scan_units:
        enum: [mm, m]
        default: mm
        description: units of the scan file's coordinates
      align:
        enum: [keep, auto]
        default: keep
        description: keep the scan's frame as world frame, or auto-align its long axis to +z
      focal_length_px:
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
        description: focal length prior in pixels; null reads it from EXIF
      max_image_size_px:
        type: integer
        minimum: 256
        default: 1024
        description: longest image side used for reconstruction (larger photos are downscaled)
  board:
    type: object
    additionalProperties: false
    required: [dictionary, squares_x, squares_y, square_mm, marker_mm]
    description: the printed ChArUco board the arm stands on; it sets the scale (needed with input.photos, not for a scan)
    properties:
      dictionary:
        type: string
        pattern: "^DICT_(4X4|5X5|6X6|7X7)_(50|100|250|1000)$|^DICT_ARUCO_(ORIGINAL|MIP_36[hH]12)$|^DICT_APRILTAG_(16[hH]5|25[hH]9|36[hH]10|36[hH]11)$"
        description: an OpenCV predefined ArUco dictionary name
      squares_x: {type: integer, minimum: 2, description: chessboard columns}
      squares_y: {type: integer, minimum: 2, description: chessboard rows}
      square_mm: {type: number, exclusiveMinimum: 0, description: printed side of a chessboard square (mm; measure the print)}
      marker_mm: {type: number, exclusiveMinimum: 0, description: printed side of an ArUco marker (mm), smaller than square_mm}
  reconstruction:
    type: object
    additionalProperties: false
    default: {}
    properties:
      matcher:
        enum: [auto, board, exhaustive, sequential]
        default: auto
        description: >
          auto = board (each photo with its 10 nearest views by the pose the board gives) from 16
          photos on, else exhaustive up to 60 images, sequential beyond
      dense:
        enum: [auto, cpu, cuda]
        default: auto
        description: auto = pycolmap PatchMatch when CUDA is present, else the CPU multi-view stereo
      max_board_residual_mm:
        type: number
        exclusiveMinimum: 0
        default: 2.0
        description: RMS residual of the board alignment above which the run stops
      min_board_images:
        type: integer
        minimum: 3
        default: 3
        description: fewest registered images that must see the board
      camera_model:
        enum: [SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV]
        default: SIMPLE_RADIAL
        description: COLMAP camera model shared by the photos of one size and focal length (one phone)
      max_num_features:
        type: integer
        minimum: 256
        maximum: 65536
        default: 4096
        description: SIFT features per image (matching time grows with its square; more than 65536 a photo is beyond what COLMAP's matcher is built for)
      dense_max_image_size_px:
        type: integer
        minimum: 256
        default: 1024
        description: longest side of the depth maps of the dense stage
      seed:
        type: integer
        minimum: 0
        default: 0
        description: seed of every RANSAC and of the mapper, for repeatable runs
      num_threads:
        type: integer
        minimum: -1
        default: -1
        description: CPU threads of SfM and stereo; -1 uses all (Snakemake passes its threads)
  crop:
    default: auto
    description: >
      what the crop removes (the board or table, the fingers, the thumb, the base).  auto (the
      default): everything from the landmarks found on the cloud (results/{case}/landmarks.json,
      docs/landmarks.md); or a mapping whose keys set base_mm, planes and/or segments by hand (a
      key left out stays auto)
    anyOf:
      - const: auto
      - type: object
        additionalProperties: false
        properties:
          base_mm:
            anyOf: [{const: auto}, {type: number}]
            default: auto
            description: >
              removes everything below z = base_mm; auto: 25 mm above the lowest height where the
              closed forearm section begins (above the board or table, any elbow support, the scan's
              open end)
          planes:
            anyOf:
              - const: auto
              - type: array
                maxItems: 3
                items:
                  type: object
                  additionalProperties: false
                  required: [name, point_mm, normal]
                  properties:
                    name: {type: string}
                    point_mm: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
                    normal: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
            default: auto
            description: >
              zero to three planes {name, point_mm, normal}, each removing the half-space its normal
              points into; the plane named thumb also places the thumb hole.  auto: a fingers plane
              across the hand below the knuckles and a thumb plane through the thumb's root (none
              for a forearm-only cloud)
          segments:
            anyOf:
              - const: auto
              - type: array
                maxItems: 2
                items:
                  type: object
                  additionalProperties: false
                  required: [name, axis_mm, radius_mm]
                  properties:
                    name: {type: string}
                    axis_mm:
                      type: array
                      minItems: 2
                      items: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
                    radius_mm:
                      type: array
                      minItems: 2
                      items: {type: number, exclusiveMinimum: 0}
            default: auto
            description: >
              zero to two tubes {name, axis_mm (a polyline, world mm), radius_mm (one per axis point)},
              each removing the points within its radius of the axis (swept spheres); the segment
              named thumb also places the thumb hole, along the tube.  auto: a thumb segment where no
              plane separates the thumb from the hand (a thumb lying along it), none otherwise; with
              planes set by hand, auto means none
  ellipses:
    type: object
    additionalProperties: false
    default: {}
    properties:
      from_mm:
        anyOf: [{const: auto}, {type: number}]
        default: auto
        description: first cutting height (mm, world z); auto = the first multiple of step_mm at or above the base
      to_mm:
        anyOf: [{const: auto}, {type: number}]
        default: auto
        description: >
          last cutting height (mm, world z); auto = the last multiple of step_mm whose band lies below
          the fingers plane over the palm (below the cloud's top without a hand)
      step_mm: {type: number, exclusiveMinimum: 0, default: 5}
      band_mm: {type: number, exclusiveMinimum: 0, default: 2}
      enclose:
        type: boolean
        default: false
        description: weight points outside the ellipse more so it envelopes the cloud (paper §5.2)
      min_points:
        type: integer
        minimum: 5
        default: 30
        description: slices with fewer points are reported and left out of E
      size_check:
        enum: [adult, child, "off"]
        default: adult
        description: >
          the arm's size against human ranges, a guard against a wrong board size or scan unit
          (the photos cannot show the scale).  adult: every circumference of E between 120 and
          450 mm (ANSUR II 2012 with a margin); child: 75 to 450 mm (children from 3 years, or a
          very small adult); off: no check (a non-human test object).  Outside the range the
          stage stops and says to measure the printed board's 100 mm bar (docs/safety.md)
  design:
    type: object
    additionalProperties: false
    default: {}
    properties:
      select:
        enum: [manual, auto]
        default: auto
        description: >
          auto: build the design-space sweep's winner (sweep/selected.json: the best-scored design
          whose creases all fold within sweep.max_crease_width_mm under the fabrication hinge,
          docs/selection.md); manual: build heights_mm, polygon_degree and weights as given
      heights_mm:
        anyOf:
          - const: auto
          - type: array
            items: {type: number}
            minItems: 2
        default: auto
        description: >
          cut heights of S (mm, world z), strictly increasing; each one a height of the ellipse
          stack (ellipses.from_mm + k ellipses.step_mm, at most ellipses.to_mm), checked with
          the config before any stage runs (with an automatic range the grid only, the range itself
          by the design stage once the landmarks exist); auto: design.cuts heights spread evenly
          over the ellipse stack, each on its grid; not used with select auto
      cuts:
        type: integer
        minimum: 2
        default: 7
        description: number of cuts with heights_mm auto (the paper's design has 7)
      polygon_degree: {type: integer, minimum: 3, maximum: 16, default: 5, description: "polygon degree n (sides of each ring); at most 16, whose sides are already under 2 cm on a forearm"}
      weights:
        type: array
        items: {type: number, minimum: 0}
        minItems: 2
        maxItems: 2
        default: [10, 1]
      tol_length_mm: {type: number, exclusiveMinimum: 0, default: 20}
      tol_developability_deg: {type: number, exclusiveMinimum: 0, default: 1}
      max_evaluations_per_cut:
        type: integer
        minimum: 1
        default: 300
        description: "optimiser budget: value evaluations per start are this times the number of cuts (the paper's 300 ζ); the sweep uses the same"
      starts:
        type: integer
        minimum: 1
        default: 1
        description: "initial guesses tried while a tolerance is still exceeded by more than 0.25 deg / 0.25 mm (lowest cost wins); the sweep uses the same, and each extra start costs about one more optimisation"
      clearance_mm:
        type: number
        minimum: 0
        maximum: 20
        default: 3
        description: >
          mean gap wanted between the arm and the orthosis' inner face (mm; docs/fit.md).  The
          ellipses the design is built on are grown by what the polygons' own stand-off leaves of
          it, and the folded form is pushed out wherever the arm would press through.  3 mm: room
          for a thin liner and for the arm's swelling over the day, a few millimetres as orthotists
          leave for a rigid shell worn for hours, and what a Yoshimura shell of 5 to 7 sides can
          reach on a forearm (its corners stand off the arm by themselves).  The sweep keeps only
          designs whose mean gap comes within 1 mm of it
      max_protrusion_mm:
        type: number
        minimum: 0
        maximum: 5
        default: 0.5
        description: >
          how far an arm point may lie outside the inner face of the realised folded form (mm,
          measured against every point of the arm within the orthosis, between the cuts too: the
          reconstruction's points within 3 mm of the ellipse stack):
          the design stage pushes the panels out to keep the arm inside, and the sweep drops a
          design whose realised form leaves more (docs/fit.md).  The fabrication stage's arm
          intrusion check uses it unless fabrication.arm_intrusion_tolerance_mm is set
  sweep:
    type: object
    additionalProperties: false
    default: {}
    properties:
      cuts:
        type: array
        items: {type: integer, minimum: 2}
        minItems: 1
        default: [5, 6, 7, 8]
        description: numbers of cuts ζ of the design-space grid (paper Table 1)
      min_gap_mm: {type: number, exclusiveMinimum: 0, default: 30, description: consecutive cuts of S at least this far apart}
      polygon_degrees:
        type: array
        items: {type: integer, minimum: 3, maximum: 16}
        minItems: 1
        default: [5, 6, 7]
        description: polygon degrees n of the grid
      weights:
        type: array
        minItems: 1
        items: {type: array, items: {type: number, minimum: 0}, minItems: 2, maxItems: 2}
        default: [[1, 1], [10, 1]]
        description: penalty weight pairs w of the grid, in this order
      max_mean_length_violation_mm: {type: number, minimum: 0, default: 0.5, description: "the paper's filter, mm"}
      max_mean_developability_violation_deg: {type: number, minimum: 0, default: 1, description: "the paper's filter, deg"}
      max_crease_width_mm:
        type: number
        exclusiveMinimum: 0
        default: 6
        description: >
          printability filter: a design passes only if every crease can fold its angle within this
          width under the fabrication section's hinge (strain at the safety factor, collision);
          at least fabrication.crease_width_mm.  6 mm: a crease takes half its width from each
          panel beside it, and the smallest panels of the grid on a forearm (inradius about 7 mm)
          then keep an 8 mm circle (a 5 mm closure hole with its 1.5 mm margin) and a third of
          their area, typical ones (about 10 mm) half (docs/selection.md).  The full hinge needs
          about 10 mm (docs/selection.md)
      shards: {type: integer, minimum: 1, maximum: 1024, default: 8, description: "jobs the grid is split into, at most 1024 (design j of subset s goes to shard (s + j) mod shards, so every shard mixes the grid's ζ, n and w)"}
      limit:
        type: [integer, "null"]
        minimum: 1
        default: null
        description: evaluate only the first N designs of the grid (a quick sweep for tests)
      score:
        type: object
        default: {}
        description: >
          selection score weights and scales per metric (docs/selection.md); a design's score is
          sum of weight * metric / scale, lower is better; metrics not given keep their defaults
        additionalProperties: false
        properties:
          twist_deg:
            $ref: "#/$defs/score_term"
            default: {weight: 1, scale: 10}
            description: band rotation beyond the ellipses' own turn, deg
          spike_excess:
            $ref: "#/$defs/score_term"
            default: {weight: 1, scale: 0.15}
            description: largest vertex radius over the regular n-gon's (affine-normalised)
          concave_share:
            $ref: "#/$defs/score_term"
            default: {weight: 1, scale: 0.05}
            description: share of zig-zag folds bent concave
          spacing_cv:
            $ref: "#/$defs/score_term"
            default: {weight: 1, scale: 0.2}
            description: coefficient of variation of the gaps of S
          surface_distance_mm:
            $ref: "#/$defs/score_term"
            default: {weight: 1, scale: 1}
            description: mean distance of the arm cloud to the folded surface, mm
          spike_mm:
            $ref: "#/$defs/score_term"
            default: {weight: 1, scale: 15}
            description: "the largest gap: how far the farthest polygon corner stands off its ellipse, mm (a spike)"
          protrusion_share:
            $ref: "#/$defs/score_term"
            default: {weight: 1, scale: 0.05}
            description: share of arm points outside the folded shell
          max_developability_violation_deg:
            $ref: "#/$defs/score_term"
            default: {weight: 1, scale: 1}
            description: "largest single-vertex defect beyond tol_F, deg: how far rigid panels fold away from the design"
          crease_utilisation:
            $ref: "#/$defs/score_term"
            default: {weight: 1, scale: 0.1}
            description: "1 - the smallest crease margin at sweep.max_crease_width_mm: prefers designs with more reserve and narrower creases"
          wrist_rotation_deg:
            $ref: "#/$defs/score_term"
            default: {weight: 1, scale: 1}
            description: "the wrist's estimated rotation under the stiffness target's test moments, the larger of bending (weakest axis) and torsion, deg: the rigid-panel reduced model calibrated on the FE (design/stiffness_estimate.py, docs/stiffness.md), computed for the sweep.stiffness_candidates best-scored printable designs; the others count as the worst of them"
          mean_length_violation_mm:
            $ref: "#/$defs/score_term"
            default: {weight: 0, scale: 0.5}
            description: the paper's metric (already bounded by the filter)
          mean_developability_violation_deg:
            $ref: "#/$defs/score_term"
            default: {weight: 0, scale: 1}
            description: the paper's metric (already bounded by the filter)
      stiffness_candidates:
        type: integer
        minimum: 0
        maximum: 1000
        default: 64
        description: >
          how many of the best-scored printable designs get the reduced stiffness estimate
          (score metric wrist_rotation_deg) before the final ranking; 0 ranks without stiffness.
          About 5 ms a design
      runners_up:
        type: integer
        minimum: 0
        default: 4
        description: designs after the winner listed in selected.json and pictured
      surface_max_points:
        type: integer
        minimum: 100
        default: 6000
        description: >
          at most this many cloud points (after averaging on a 4 mm grid; an even subsample
          beyond) are compared with each folded surface
  fabrication:
    type: object
    additionalProperties: false
    default: {}
    properties:
      crease_width_mm:
        type: number
        minimum: 0.5
        maximum: 10
        default: 3
        description: >
          smallest width of a crease between two panels; each crease is made as wide as its fold
          angle needs for the strain allowables and collision (mechanics/hinge.py,
          docs/fabrication_mechanics.md), never narrower than this.  0.5 to 10 mm:
          a narrower strip of flexible material between two rigid panels is below what a PolyJet
          print reliably separates; a wider one leaves the panels (edges of a few centimetres on
          a forearm) little rigid area, as each loses half the crease width on every side
      thickness_mm:
        type: number
        minimum: 0.5
        maximum: 10
        default: 3
        description: >
          sheet thickness, extruded towards the outer side of the arm.  0.5 to 10 mm: hand
          orthoses are a few millimetres thick; a thinner printed sheet warps and tears, and in
          a thicker one creases of a few millimetres cannot fold (a valley fold closes at
          2 atan(w / 2t)) while the part's mass grows to the better part of a kilogram
      hinge:
        enum: [membrane, full]              # the kinds of mechanics/hinges (tests/test_hinge_registry.py)
        x-thinner-than-sheet: [membrane]    # kinds whose hinge_thickness_mm must be below thickness_mm
        default: membrane
        description: >
          hinge cross-section (docs/fabrication_mechanics.md).  membrane: a thin compliant layer of
          hinge_thickness_mm on the inner (arm) side under the whole sheet, the rigid panels on it
          and an open groove between them (it opens upwards, so the part still prints flat without
          supports; valley grooves get bevelled walls where the panels would otherwise collide):
          the strain scales with the membrane, not the sheet, so its creases stay narrow, but its
          stretch makes the print soft (docs/stiffness.md).  full: the paper's strained joint,
          compliant material through the whole thickness (a crease then needs about three times
          the width for the same fold, so raise sweep.max_crease_width_mm to about 10 mm); about
          six times as stiff on the arm
      hinge_thickness_mm:
        type: number
        minimum: 0.3
        maximum: 5
        default: 1
        description: >
          membrane thickness h (hinge membrane; must be below thickness_mm).  0.3 to 5 mm: a thinner
          elastomer film tears in handling; the strain at a given width grows with h.  1 mm keeps the
          default design's creases at 3 to 5 mm within the default allowables
      arm_intrusion_tolerance_mm:
        type: [number, "null"]
        minimum: 0
        maximum: 10
        default: null
        description: >
          folded-solid check: how far the folded orthosis' inner face may lie inside the arm cloud.
          null (default): design.max_protrusion_mm, the limit the design stage fitted the folded
          form to (docs/fit.md), here measured on the printed panels against the whole cloud.
          Measured inside the sheet (docs/fabrication_mechanics.md), so it must be below
          thickness_mm; the depth is that of the fifth deepest cloud point, so a few stray points
          do not decide it.  At most 10 mm: beyond, the orthosis would press into the arm
      printer:
        type: object
        additionalProperties: false
        default: {}
        description: the multi-material PolyJet printer; the part is placed flat and centred on its tray
        properties:
          name: {type: string, minLength: 1, default: Stratasys Objet500 Connex, description: printer named in the 3MF metadata and the ticket}
          tray_mm:
            type: array
            items: {type: number, exclusiveMinimum: 0, maximum: 2000}
            minItems: 3
            maxItems: 3
            default: [490, 390, 200]
            description: >
              build volume x, y, z; a part that does not fit (even rotated) is refused.  Each at
              most 2000 mm: the largest PolyJet trays are about a metre
          margin_mm: {type: number, minimum: 0, maximum: 50, default: 5, description: "kept free along the tray edges; at most 50 mm (a wider margin wastes most of a tray)"}
      materials:
        type: object
        additionalProperties: false
        default: {}
        description: densities and elongation at break are datasheet estimates (docs/method.md section 6)
        properties:
          rigid:
            type: object
            additionalProperties: false
            default: {}
            description: the panels
            properties:
              name: {type: string, pattern: "^[A-Za-z0-9_.+-]+$", default: VeroWhitePlus, description: rigid material name in the 3MF}
              density_g_cm3: {type: number, minimum: 0.5, maximum: 3, default: 1.175, description: "estimate from the datasheet, for the mass on the ticket; 0.5 to 3 g/cm³ (printing polymers are about 1.1 to 1.3; a value outside is most likely in another unit, e.g. kg/m³)"}
              display_color:
                type: array
                items: {type: integer, minimum: 0, maximum: 255}
                minItems: 3
                maxItems: 3
                default: [240, 240, 235]
              elongation_at_break_pct: {type: [number, "null"], exclusiveMinimum: 0, maximum: 1000, default: null, description: "not used for the rigid panels (they do not bend); at most 1000 % (no printable material stretches further)"}
          compliant:
            type: object
            additionalProperties: false
            default: {}
            description: the crease network (strained joints)
            properties:
              name: {type: string, pattern: "^[A-Za-z0-9_.+-]+$", default: Agilus30Black, description: compliant material name in the 3MF}
              density_g_cm3: {type: number, minimum: 0.5, maximum: 3, default: 1.145, description: "estimate from the datasheet, for the mass on the ticket; 0.5 to 3 g/cm³ (printing elastomers are about 1.1 to 1.2; a value outside is most likely in another unit, e.g. kg/m³)"}
              display_color:
                type: array
                items: {type: integer, minimum: 0, maximum: 255}
                minItems: 3
                maxItems: 3
                default: [45, 45, 45]
              elongation_at_break_pct:
                type: number
                minimum: 10
                maximum: 1000
                default: 220
                description: >
                  elongation at break of the crease material (Agilus30 datasheet 220-270 %, low end; an
                  estimate, docs/fabrication_mechanics.md); divided by safety_factor it is the tensile
                  strain a crease may reach.  10 to 1000 %: below 10 % the material is not compliant (and
                  a fraction such as 2.2 for 220 % is refused), printable elastomers stay well below 1000 %
              safety_factor:
                type: number
                minimum: 1
                maximum: 20
                default: 4
                description: >
                  tensile strain allowed in a crease = elongation_at_break_pct / safety_factor, for a hinge
                  folded again and again (the paper's full-thickness creases at about their break strain
                  cracked after a few trials).  4 is an estimate (docs/fabrication_mechanics.md); measure
                  yours with orthosis coupon.  1 to 20: 1 designs to break
              compression_allowable_pct:
                type: number
                exclusiveMinimum: 0
                maximum: 100
                default: 25
                description: >
                  compressive strain a crease may reach on a valley fold, used as is (an allowable, not
                  divided by safety_factor).  25 % is an estimate: the compression at which elastomers
                  are routinely held in compression-set tests (ISO 815-1) and recover;
                  docs/fabrication_mechanics.md.  At most 100 % (the material squeezed to nothing)
      closure:
        type: object
        additionalProperties: false
        default: {}
        description: >
          features that hold the overlap closed, through the overlap column and the column it
          closes onto (aligned when folded); holes for Chicago screws, rivets, cable ties or a
          laced cord (default), slots for a hook-and-loop strap, or none
        properties:
          kind: {enum: [holes, slots, none], default: holes, description: closure feature cut through the overlapping columns}
          hole_diameter_mm: {type: number, minimum: 1, maximum: 20, default: 5, description: "closure hole diameter (fits a Chicago screw, rivet or cable tie); 1 to 20 mm: such fasteners and laces take a few millimetres, a larger hole weakens the overlap"}
          slot_length_mm: {type: number, minimum: 5, maximum: 60, default: 22, description: "strap width + 2 mm; 5 to 60 mm (hook-and-loop straps for an orthosis are 10 to 50 mm wide)"}
          slot_width_mm: {type: number, minimum: 1, maximum: 15, default: 4, description: "strap slot width; 1 to 15 mm (a strap is a few millimetres thick)"}
          per_band: {type: integer, minimum: 1, maximum: 2, default: 1, description: feature pairs per band}
          margin_mm: {type: number, minimum: 0, maximum: 10, default: 1.5, description: "rigid material kept around a feature; at most 10 mm (more leaves no room for the feature on a panel)"}
      thumb_hole:
        type: object
        additionalProperties: false
        default: {}
        description: cut where the thumb crosses the folded orthosis (needs a crop plane named thumb)
        properties:
          enabled: {type: boolean, default: true, description: cut the thumb hole whenever a thumb plane is configured}
          clearance_mm: {type: number, minimum: 0, maximum: 30, default: 3, description: "added to the fitted thumb radius; at most 30 mm (a thumb is about 10 mm in radius; more cuts away the band around it)"}
          soft_rim: {type: boolean, default: true, description: line the hole with crease material}
          min_points: {type: integer, minimum: 3, default: 50, description: fewest thumb points beside the orthosis for a hole (fewer gives a warning and no hole)}
      vents:
        type: object
        additionalProperties: false
        default: {}
        description: >
          vent holes through the rigid panels for ventilation and hygiene (fabrication/vents.py): one
          round hole per panel at its incentre, cut only where the stiffness stage's FE leaves the
          panel stress and the stiffness target intact (docs/stiffness.md)
        properties:
          enabled: {type: boolean, default: true, description: cut vent holes where the stiffness stage allows them}
          diameter_mm: {type: number, minimum: 2, maximum: 30, default: 10, description: "largest vent hole; 2 to 30 mm (below 2 mm a PolyJet hole fills with support-free resin bleed; beyond 30 mm the panels of an arm-sized design have no rigid area left)"}
          min_diameter_mm: {type: number, minimum: 1, maximum: 30, default: 4, description: "a panel that cannot take a hole this large gets none; 1 to 30 mm"}
          margin_mm: {type: number, minimum: 0.5, maximum: 10, default: 3, description: "rigid material kept between a vent and the panel's edge; 0.5 to 10 mm"}
          max_stress_share:
            type: number
            exclusiveMinimum: 0
            maximum: 1
            default: 0.25
            description: >
              a panel gets a vent only where its peak von Mises stress under the stiffness load cases,
              without vents, is below this share of the rigid material's allowable stress
              (stiffness.panel_allowable_mpa): a hole concentrates stress about threefold (Kirsch)
      crease_fe:
        type: boolean
        default: false
        description: >
          also check every membrane crease with a large-deformation FE of its cross-section (CalculiX,
          neo-Hookean Agilus30, one run per fold sense and width, about a minute on two cores): the
          strain averaged over 0.25 mm at the groove edge against the allowables, the peak and the peel
          stress at the edge, and the arc model's calibration (FE over arc); off by default, which keeps
          make run within its three minutes (docs/fabrication_mechanics.md)
      fold_check:
        enum: [warn, error]
        default: error
        description: >
          what a failing fold check (a crease past its allowable, or panels colliding at its width)
          or folded-solid check (panels interpenetrating, the inner face cutting into the arm)
          causes: error stops the run with a one-line message naming the crease or face and the key
          to change, warn writes the print job anyway
      patient_label:
        type: [string, "null"]
        maxLength: 200
        default: null
        description: written into the 3MF and the ticket only when set (no patient data otherwise)
      render: {type: boolean, default: true, description: write fabrication/render.png}
  stiffness:
    type: object
    additionalProperties: false
    default: {}
    description: >
      the stiffness stage (docs/stiffness.md): the folded print on the arm as a CalculiX finite-element
      model (VeroWhitePlus panels, Agilus30 membrane, closure fastened, forearm end held), wrist moments
      on the hand end, and the target an immobilising orthosis must reach
    properties:
      hand:
        enum: [right, left]
        default: right
        description: >
          which hand the orthosis is for: it decides which way is palmar, so which bending sense is
          flexion and which is extension, and which twist is pronation
      hand_weight_moment_nm: {type: number, exclusiveMinimum: 0, maximum: 5, default: 0.3, description: "the hand's own weight about the wrist with the forearm level (about 0.45 kg at 70 mm: 0.3 N·m); at most 5 N·m"}
      target:
        type: object
        additionalProperties: false
        default: {}
        description: what an immobilising orthosis must hold (the ticket says whether the print does)
        properties:
          hand_weight_max_deg: {type: number, exclusiveMinimum: 0, maximum: 45, default: 1, description: "largest wrist rotation under the hand's weight, any bending direction"}
          bending_moment_nm: {type: number, exclusiveMinimum: 0, maximum: 20, default: 2, description: "flexion-extension and radial-ulnar test moment; at most 20 N·m (about the strongest voluntary wrist moment)"}
          bending_max_deg: {type: number, exclusiveMinimum: 0, maximum: 45, default: 5, description: largest wrist rotation under the bending test moment}
          torsion_moment_nm: {type: number, exclusiveMinimum: 0, maximum: 20, default: 1, description: "pronation-supination test torque; at most 20 N·m"}
          torsion_max_deg: {type: number, exclusiveMinimum: 0, maximum: 45, default: 5, description: largest forearm twist under the test torque}
      compare_hinges: {type: boolean, default: true, description: "also compute the same design with every other hinge kind (its own crease widths and vents; solved alongside this print) and show them in the ticket: stiffness against the worst crease margin"}
      fold_stops: {type: boolean, default: true, description: "model the bevelled valley walls bearing on each other once their clearance closes (gap elements); false: the walls never touch"}
      held_length_mm: {type: number, minimum: 5, maximum: 100, default: 30, description: "length of the forearm end held and of the hand end the moment is put on, along the arm; 5 to 100 mm"}
      mesh:
        type: object
        additionalProperties: false
        default: {}
        properties:
          crease_mm: {type: number, minimum: 0.3, maximum: 5, default: 2, description: element size in and near the creases}
          panel_mm: {type: number, minimum: 1, maximum: 30, default: 16, description: "element size inside the panels (rigid: coarse is enough; 10 mm changes the stiffness by 1 %)"}
      rigid_young_mpa: {type: number, minimum: 100, maximum: 10000, default: 2000, description: "VeroWhitePlus tensile modulus (datasheet 2000-3000 MPa, low end: an estimate)"}
      compliant_shore_a: {type: number, minimum: 10, maximum: 95, default: 30, description: "Agilus30 hardness; its modulus follows by Ruess' relation (an estimate)"}
      panel_allowable_mpa: {type: number, exclusiveMinimum: 0, maximum: 200, default: 25, description: "von Mises stress a panel may carry under the test moments (VeroWhitePlus tensile strength 50-65 MPa over a safety factor of 2; an estimate)"}
      threads: {type: integer, minimum: 1, maximum: 64, default: 2, description: "load cases solved at once, one CalculiX process each (its solver gains little from threads)"}
      timeout_s: {type: number, minimum: 10, maximum: 3600, default: 300, description: the longest one CalculiX run may take}
$defs:
  score_term:
    type: object
    additionalProperties: false
    properties:
      weight: {type: number, minimum: 0, description: importance of the metric (0 leaves it out)}
      scale: {type: number, exclusiveMinimum: 0, description: the metric value that costs one point}
