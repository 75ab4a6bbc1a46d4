"""Phase 2 of the method: the Yoshimura crease pattern around chosen ellipses.

Modules
-------
ellipse_set          ellipses.json -> :class:`~design.ellipse_set.EllipseSet`, the ellipse stack E (or a subset S) as arrays
yoshimura            polygon vertices (Eq. 6-8), sides (Eq. 9), folded and flat connectivity, sector angles, areas
problem_index        index arrays of Eq. 10's penalised problem that depend on (zeta, n) only
optimize             Eq. 10 by Levenberg-Marquardt on an exact-hinge model, analytic derivatives, one design
optimize_batch       Eq. 10 for many designs at once (the same solver over a batch)
_lm_kernel           compiled (numba) kernel of the Eq. 10 solver, one design per call
_phase_kernel        compiled kernel of the initial guess's phase search
unfold               flat development, overlap column, crease assignment, fold angles
realise              the folded state of the flat pattern nearest to the design (a strain budget on the development)
fit                  the fit on the arm: signed arm-to-inner-face distances, the clearance, the refinement
_mesh_kernel         compiled point-to-tube queries of the fit: nearest face and foot point, ray crossings
_mesh_reference      NumPy reference of _mesh_kernel (tests and bench)
export_svg           1:1 printable crease pattern (SVG, for a paper test fold)
fold_file            FOLD 1.2 (creasePattern and foldedForm frames): writer, reader/validator, fold angles
stage                the ``design`` stage: ellipses.json -> design.json, folded.ply, crease_pattern.svg/.fold, figure
cli                  ``orthosis design``
sweep_grid           the design-space grid of the paper's Table 1: subsets, canonical order, shards
sweep                one shard of the grid evaluated in one process
sweep_design         one design's row of the shard table (the per-design path), list-column formatting
sweep_batch          the same rows for many designs at once (batched solver and row metrics)
_surface_kernel      compiled kernel of the sweep's surface metrics per design
select               the sweep's filter (paper §4.2) and the automatic choice of a design
sweep_figures        figures of the design-space sweep (PNG, matplotlib Agg)
sweep_cli            ``orthosis sweep-shard``
sweep_cli_gather     ``orthosis sweep-gather``: shards -> designs.csv, filter, automatic selection
sweep_cli_figures    ``orthosis sweep-figures``: the sweep's figures from what the gather wrote
tolerances           the package's numerical tolerances

Numerical tolerances live in :mod:`design.tolerances`, in one place.  (This
file holds no code: an editable install made before it existed maps the
package as a namespace, and the ``orthosis`` script would then not run it.)
"""
