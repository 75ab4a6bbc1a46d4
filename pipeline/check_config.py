"""``orthosis check-config FILE``: validate a config file and print it with defaults filled in.

A config that names a case sheet (``cases:``) is printed case by case (case -> config).  Bad
input is one line naming the file and line (pipeline.config.read_config_file)."""

from __future__ import annotations

import argparse
import json

from pipeline.cases import workflow_cases
from pipeline.config import read_config_file, validate_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("configfile", nargs="?", default="configs/config.yaml")


def run(args: argparse.Namespace) -> None:
    config = read_config_file(args.configfile)
    if "cases" in config:
        print(json.dumps(workflow_cases(config, source=str(args.configfile)), indent=2))
    else:
        print(json.dumps(validate_config(config, str(args.configfile)), indent=2))
