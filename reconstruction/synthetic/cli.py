"""`orthosis synthetic-arm`: generate the bundled synthetic arm dataset.

    orthosis synthetic-arm --out data/synthetic_arm --config configs/config.yaml --views 40 --seed 1729

The board comes from the config's ``board`` section (only that section is read, so the
config's photo folder need not exist yet); everything else from SyntheticArmOptions.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import yaml

from pipeline.errors import InputError
from reconstruction.board import BoardSpec
from reconstruction.synthetic.generate import DEFAULT_SEED, SyntheticArmOptions, generate_synthetic_arm


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="data/synthetic_arm", help="output folder (replaced as a whole)")
    parser.add_argument("--config", default="configs/config.yaml", help="config whose `board` section is used")
    parser.add_argument("--views", type=int, default=SyntheticArmOptions.views, help="number of photos")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help="random seed (textures, poses, noise)")
    parser.add_argument("--options", default=None,
                        help="JSON object of further SyntheticArmOptions fields, e.g. '{\"noise_sigma\": 1.0}'")


def board_from_config(path: str | Path) -> BoardSpec:
    """The BoardSpec of a config file's ``board`` section; InputError naming the file otherwise."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: config file not found")
    try:
        config = yaml.safe_load(path.read_text())
    except yaml.YAMLError:
        raise InputError(f"{path}: not valid YAML") from None
    if not isinstance(config, dict) or "board" not in config:
        raise InputError(f"{path}: no `board` section; expected board: {{dictionary, squares_x, squares_y, "
                         "square_mm, marker_mm}")
    try:
        return BoardSpec.from_dict(config["board"])
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def run(args: argparse.Namespace) -> None:
    extra = {}
    if args.options:
        try:
            extra = json.loads(args.options)
        except json.JSONDecodeError as exc:
            raise InputError(f"--options: not valid JSON ({exc.msg}); expected a JSON object") from None
        if not isinstance(extra, dict):
            raise InputError("--options: expected a JSON object of SyntheticArmOptions fields")
    options = SyntheticArmOptions.from_dict({**extra, "views": args.views, "seed": args.seed})
    generate_synthetic_arm(args.out, board_from_config(args.config), options)
