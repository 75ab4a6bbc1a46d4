# Shared helpers for all rule files.  CASE, config and FINAL_OUTPUTS come from
# the Snakefile.  Shell commands call the `orthosis` console script of the
# interpreter that runs Snakemake, so a venv works without activating it.
import os
import sys

os.environ["PATH"] = os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", "")


def section_json(*keys):
    """Canonical JSON of a config section, for params: (a change reruns the rule)."""
    node = config
    for key in keys:
        node = node[key]
    return json.dumps(node, sort_keys=True, separators=(",", ":"))
