# Fabrication (paper §3.3): the flat crease pattern -> rigid panels and compliant creases ->
# multi-material 3MF, per-material STLs, a print ticket, a render of the tray and one of the
# folded solid on the arm.  The fold check and the folded-solid check stop the rule
# (fabrication.fold_check: error) before anything is written.  The arguments carry the whole
# fabrication section.  Inputs, outputs and arguments: the stage graph (stagegraph/).
#
# The STLs are named after the materials, which a case may set: one rule per material pair, each
# for the cases that print with it (a single `fabricate` rule when all cases share the pair).
import re as _re


# The folded print on the arm as a CalculiX finite-element model (docs/stiffness.md): how far the
# wrist turns under the test moments and the hand's weight, whether the stiffness target holds,
# and which vent holes the panels can spare.  Its stiffness.json feeds the fabrication rule (vents,
# ticket).  One CalculiX process per load case, `stiffness.threads` at a time.
rule stiffness:
    input:
        unpack(stage_inputs("stiffness")),
    output:
        **stage_outputs("stiffness"),
    params:
        args=stage_args("stiffness"),
    threads: lambda wildcards: int(CASES[wildcards.case]["stiffness"]["threads"])
    resources:
        mem_mb=lambda wildcards: 2500 * int(CASES[wildcards.case]["stiffness"]["threads"]) + 1500,
        runtime=15,
    benchmark:
        benchmark_tsv("stiffness")
    log:
        stage_log("stiffness"),
    shell:
        "orthosis --log {log} {params.args}"


_FAB_GROUPS = {}
for _case, _cfg in CASES.items():
    _FAB_GROUPS.setdefault(stagegraph.material_names(_cfg), []).append(_case)

for _k, (_pair, _cases) in enumerate(sorted(_FAB_GROUPS.items())):

    rule:
        name:
            "fabricate" if len(_FAB_GROUPS) == 1 else f"fabricate_{_k + 1}"
        input:
            unpack(stage_inputs("fabricate")),
        output:
            **stage_outputs("fabricate", CASES[_cases[0]]),
        wildcard_constraints:
            case="|".join(_re.escape(c) for c in sorted(_cases, key=len, reverse=True)),
        params:
            args=stage_args("fabricate"),
        # the crease cross-section FE (fabrication.crease_fe) runs two CalculiX processes
        threads: lambda wildcards: 2 if CASES[wildcards.case]["fabrication"]["crease_fe"] else 1
        resources:
            mem_mb=4000,
            runtime=10,
        benchmark:
            benchmark_tsv("fabricate")
        log:
            stage_log("fabricate"),
        shell:
            "orthosis --log {log} {params.args}"
