# Origami orthosis: phone photos or a scan -> ellipse stack -> Yoshimura
# crease pattern -> multi-material 3MF.  This file only validates the config
# and includes one rule file per stage; see pipeline/rules/*.smk.
import json
import sys

from snakemake.utils import min_version

min_version("9.0")


# The default case unless --configfile names others (which then replace it,
# rather than being merged into it key by key).
if not workflow.overwrite_configfiles:

    configfile: "configs/config.yaml"



from pipeline.config import validate_config
from pipeline.errors import InputError

CONFIG_SOURCE = ", ".join(map(str, workflow.overwrite_configfiles)) or "configs/config.yaml"
try:
    validate_config(config, source=CONFIG_SOURCE)
except InputError as exc:
    sys.stderr.write(f"error: {exc}\n")
    sys.exit(2)

report: "report/workflow.rst"


CASE = config["case"]


include: "pipeline/rules/common.smk"
include: "pipeline/rules/reconstruction.smk"
include: "pipeline/rules/ellipses.smk"
include: "pipeline/rules/design.smk"
include: "pipeline/rules/sweep.smk"
include: "pipeline/rules/fabrication.smk"
include: "pipeline/rules/report.smk"


# Every rule's outputs, read from the rules themselves (the landmarks only when a crop or
# ellipse-range key is auto).
rule all:
    input:
        rules.landmarks.output if NEEDS_LANDMARKS else [],
        rules.reconstruct.output,
        rules.crop.output,
        rules.ellipses.output,
        rules.design.output,
        rules.sweep_gather.output,
        rules.sweep_figures.output,
        rules.fabricate.output,
        rules.report_reconstruction.output,
        rules.report_ellipses.output,
        rules.report_design.output,
        rules.report_sweep.output,
        rules.report_fabrication.output,
    default_target: True
