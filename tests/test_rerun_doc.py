"""docs/rerun.md's table is the stage graph's own answer, and it says what the rules do."""

from __future__ import annotations

from stagegraph.rerun_doc import DOC_PATH, render, rerun_table


def test_the_rerun_table_is_current():
    doc = DOC_PATH.read_text()
    assert render(doc) == doc, "docs/rerun.md is out of date: run `python -m stagegraph.rerun_doc`"


def test_the_table_knows_what_the_hinge_keys_rerun():
    table = {k: set(stages) for stages, keys in rerun_table() for k in keys}
    # the gather's printability filter and the design stage read the crease width; the shards do not
    assert {"sweep_gather", "design", "fabricate"} <= table["fabrication.crease_width_mm"]
    assert "sweep_shard" not in table["fabrication.crease_width_mm"]
    # a key the fabrication alone reads
    assert table["fabrication.printer.margin_mm"] == {"fabricate", "report_fabrication"}
    # the board scales the reconstruction: everything
    assert "reconstruct" in table["board.square_mm"] and "report_fabrication" in table["board.square_mm"]
