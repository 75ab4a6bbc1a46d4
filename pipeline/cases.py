"""Many patients in one run: the case sheet (``configs/cases.tsv``), as the Snakemake workflow
catalog's ``samples.tsv``.

A config either is one case (``case:``, ``input:``, overrides) or names a sheet with ``cases:``.
The sheet is tab-separated, one row per patient, with a header naming its columns:

    case        the case name (results/{case}/, logs/{case}/)            required
    photos      a folder of photos                                         photos or scan
    scan        a PLY/OBJ/STL scan instead of photos
    scan_units  the scan's unit (mm, cm, m, in)                            optional
    align       the scan's alignment (auto, keep)                          optional
    board       the board as a YAML flow mapping, e.g. {dictionary: DICT_5X5_100, squares_x: 7,
                squares_y: 5, square_mm: 40, marker_mm: 30}                optional
    overrides   any other config keys as a YAML flow mapping, e.g. {sweep: {shards: 4}}

An empty cell means "not given".  Each case's config is the sheet's config (every key but
``cases``) with the row on top, validated like a single-case config; a bad row stops the run
with one line naming the sheet, its line and the key.  Lines starting with ``#`` are comments.
"""

from __future__ import annotations

import copy
import csv
from pathlib import Path
from typing import Any

import yaml

from pipeline.config import validate_config
from pipeline.errors import InputError

COLUMNS = ("case", "photos", "scan", "scan_units", "align", "board", "overrides")


def _merge(base: dict, top: dict) -> dict:
    """``base`` with ``top`` on top, mappings merged key by key (a copy)."""
    out = copy.deepcopy(base)
    for k, v in top.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def _flow_mapping(text: str, where: str, column: str) -> dict:
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = None
    if not isinstance(value, dict):
        raise InputError(f"{where}: column {column}: {text!r} is not accepted; expected a YAML mapping such as "
                         + ("{dictionary: DICT_5X5_100, squares_x: 7, squares_y: 5, square_mm: 40, marker_mm: 30}"
                            if column == "board" else "{sweep: {shards: 4}}"))
    return value


def row_config(row: dict[str, str], where: str) -> dict:
    """The config keys one sheet row sets."""
    out: dict[str, Any] = {"case": row["case"]}
    inp = {k: row[k] for k in ("photos", "scan", "scan_units", "align") if row.get(k)}
    if inp:
        out["input"] = inp
    if row.get("board"):
        out["board"] = _flow_mapping(row["board"], where, "board")
    if row.get("overrides"):
        over = _flow_mapping(row["overrides"], where, "overrides")
        for key in ("case", "input", "cases"):
            if key in over:
                raise InputError(f"{where}: column overrides: key {key!r} is not accepted there; expected it in "
                                 f"its own column" if key != "cases" else f"{where}: column overrides: a sheet "
                                 "cannot name another sheet (cases)")
        out = _merge(over, out)
    return out


def read_case_sheet(path: str | Path) -> list[tuple[str, dict]]:
    """[(where, row config)] of a case sheet, in its order; InputError naming the file and line."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: case sheet not found (config key cases); expected a tab-separated file "
                         f"with the columns {', '.join(COLUMNS)}")
    lines = [(n, line) for n, line in enumerate(path.read_text().splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{path}: the case sheet is empty; expected a header line and one row per case")
    header_line, header = lines[0][0], next(csv.reader([lines[0][1]], delimiter="\t"))
    header = [h.strip() for h in header]
    unknown = [h for h in header if h not in COLUMNS]
    if unknown or "case" not in header:
        raise InputError(f"{path}:{header_line}: column {(unknown or ['(no case column)'])[0]!r} is not accepted; "
                         f"expected a header of tab-separated columns from {', '.join(COLUMNS)}, case first")
    rows, seen = [], set()
    for n, line in lines[1:]:
        cells = [c.strip() for c in next(csv.reader([line], delimiter="\t"))]
        where = f"{path}:{n}"
        if len(cells) > len(header):
            raise InputError(f"{where}: {len(cells)} cells for {len(header)} columns; expected tab-separated cells "
                             f"under {', '.join(header)}")
        row = dict(zip(header, cells + [""] * (len(header) - len(cells))))
        if not row["case"]:
            raise InputError(f"{where}: column case is empty; expected the case's name")
        if row["case"] in seen:
            raise InputError(f"{where}: case {row['case']!r} is given twice; expected one row per case")
        seen.add(row["case"])
        rows.append((f"{where} (case {row['case']})", row_config(row, where)))
    if not rows:
        raise InputError(f"{path}: no case rows under the header; expected one row per case")
    return rows


def workflow_cases(config: dict, source: str = "config", base_dir: str | Path = ".") -> dict[str, dict]:
    """case name -> validated config, for a single-case config or one that names a sheet (``cases``)."""
    if not isinstance(config, dict):
        raise InputError(f"{source}: expected a YAML mapping of config keys, got {type(config).__name__}")
    sheet = config.get("cases")
    if sheet is None:
        validate_config(config, source=source, base_dir=base_dir)
        return {config["case"]: config}
    if not isinstance(sheet, str) or not sheet:
        raise InputError(f"{source}: cases: {sheet!r} is not accepted; expected the path of a case sheet "
                         "(configs/cases.tsv)")
    for key in ("case", "input"):
        if key in config:
            raise InputError(f"{source}: {key}: is not accepted beside cases: {sheet}; expected it in the sheet's "
                             f"{key if key == 'case' else 'photos/scan'} column")
    shared = {k: v for k, v in config.items() if k != "cases"}
    sheet_path = Path(base_dir) / sheet
    out = {}
    for where, row in read_case_sheet(sheet_path):
        out[row["case"]] = validate_config(_merge(shared, row), source=where, base_dir=base_dir)
    return out
