# Phase 1 (§3.1) input: photos (or a scan) -> metric, board-aligned cloud -> landmarks (base,
# wrist, thumb, fingers: the automatic crop and ellipse range, landmarks.json) -> cleaned, cropped
# arm.  The landmarks rule runs when a crop or ellipse-range key is auto (the default); the
# stages then read landmarks.json for those keys (CROP_INPUTS, landmarks_arg: common.smk).
# CASE and config come from the Snakefile, section_json from common.smk.  The
# params carry whole config sections, so changing any of their keys reruns the rule.  Captions
# are resolved relative to this file, hence ../report/.


rule reconstruct:
    input:
        reconstruction_source,
    output:
        points=f"results/{CASE}/reconstruction/points.ply",
        report=f"results/{CASE}/reconstruction/report.json",
        sparse=directory(f"results/{CASE}/reconstruction/sparse"),
    params:
        input=section_json("input"),
        # a scan case needs no board section
        board=json.dumps(config.get("board"), sort_keys=True, separators=(",", ":")),
        options=section_json("reconstruction"),
        out=lambda wildcards, output: os.path.dirname(output.points),
    threads: workflow.cores
    resources:
        mem_mb=8000,
        runtime=30,
    benchmark:
        benchmark_tsv("reconstruct")
    log:
        f"logs/{CASE}/reconstruct.log",
    shell:
        "orthosis --log {log} reconstruct --input {params.input:q} --board {params.board:q} "
        "--options {params.options:q} --out {params.out:q} --threads {threads}"


rule landmarks:
    input:
        points=f"results/{CASE}/reconstruction/points.ply",
    output:
        landmarks=LANDMARKS_JSON,
        figure=report(
            f"results/{CASE}/figures/landmarks.png",
            caption="../report/reconstruction_landmarks.rst",
            category="Reconstruction",
        ),
    params:
        crop=section_json("crop"),
        # only the keys the landmarks use: other ellipse settings do not rerun them (and the crop)
        ellipses=json.dumps({k: config["ellipses"][k] for k in ("from_mm", "to_mm", "step_mm", "band_mm")},
                            sort_keys=True, separators=(",", ":")),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    benchmark:
        benchmark_tsv("landmarks")
    log:
        f"logs/{CASE}/landmarks.log",
    shell:
        "orthosis --log {log} landmarks --points {input.points:q} --out {output.landmarks:q} "
        "--crop {params.crop:q} --ellipses {params.ellipses:q} --figure {output.figure:q}"


rule crop:
    input:
        **CROP_INPUTS,
    output:
        cropped=f"results/{CASE}/cropped.ply",
        # what the crop found about the thumb, for the fabrication stage's thumb hole: the points
        # beyond the "thumb" plane (none without one) and the crop as applied
        thumb=f"results/{CASE}/thumb.ply",
        record=f"results/{CASE}/crop.json",
        figure=report(
            f"results/{CASE}/figures/crop.png",
            caption="../report/reconstruction_crop.rst",
            category="Reconstruction",
        ),
    params:
        crop=section_json("crop"),
        landmarks=landmarks_arg,
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
    benchmark:
        benchmark_tsv("crop")
    log:
        f"logs/{CASE}/crop.log",
    shell:
        "orthosis --log {log} crop --points {input.points:q} --out {output.cropped:q} "
        "--thumb {output.thumb:q} --record {output.record:q} "
        "--crop {params.crop:q} --figure {output.figure:q} {params.landmarks}"
