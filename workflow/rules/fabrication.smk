# Fabrication (paper §3.3): the flat crease pattern -> strained-joint bodies (rigid
# panels + compliant crease network) -> multi-material 3MF for the PolyJet printer,
# per-material STLs, a print ticket, a render of the tray and one of the folded solid on the
# arm for the report.  The fold check and the folded-solid check stop the rule
# (fabrication.fold_check: error) before anything is written.
# CASE, config and json come from the Snakefile.  `params.options`
# carries the whole fabrication section (any change reruns the rule); the crop stage's
# crop.json and thumb.ply place the thumb hole (its "thumb" plane and the points beyond it).  ellipses.json gives
# the ticket its first section: the scale (board or scan unit) and the arm's circumferences.
# Captions resolve relative to this file, hence ../report/.

FAB_DIR = f"results/{CASE}/fabrication"
FAB_RIGID = config["fabrication"]["materials"]["rigid"]["name"]
FAB_COMPLIANT = config["fabrication"]["materials"]["compliant"]["name"]


rule fabricate:
    input:
        fold=f"results/{CASE}/design/crease_pattern.fold",
        design=f"results/{CASE}/design/design.json",
        # the crop stage's outputs: the arm, the thumb-side points and the crop as applied
        cloud=f"results/{CASE}/cropped.ply",
        thumb=f"results/{CASE}/thumb.ply",
        crop=f"results/{CASE}/crop.json",
        ellipses=f"results/{CASE}/ellipses.json",
    output:
        threemf=f"{FAB_DIR}/orthosis.3mf",
        ticket=f"{FAB_DIR}/ticket.json",
        ticket_md=f"{FAB_DIR}/ticket.md",
        stl_rigid=f"{FAB_DIR}/panels_{FAB_RIGID}.stl",
        stl_compliant=f"{FAB_DIR}/creases_{FAB_COMPLIANT}.stl",
        render=report(
            f"{FAB_DIR}/render.png",
            caption="../report/fabrication_render.rst",
            category="Fabrication",
        ),
        folded=report(
            f"{FAB_DIR}/folded_on_arm.png",
            caption="../report/fabrication_folded.rst",
            category="Fabrication",
        ),
    params:
        # render.png and folded_on_arm.png are declared outputs, so they are always drawn here
        options=json.dumps({**config["fabrication"], "render": True}, sort_keys=True),
        out_dir=lambda wildcards, output: os.path.dirname(output.threemf),
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
    benchmark:
        benchmark_tsv("fabricate")
    log:
        f"logs/{CASE}/fabrication.log",
    shell:
        "orthosis --log {log} fabricate --fold {input.fold:q} --design {input.design:q} "
        "--cloud {input.cloud:q} --thumb {input.thumb:q} --crop {input.crop:q} --ellipses {input.ellipses:q} "
        "--out-dir {params.out_dir:q} --options {params.options:q}"
