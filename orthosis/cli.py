"""`orthosis` command line: run any stage by hand, outside Snakemake.

Each stage lives in its own module, which exposes

    add_arguments(parser: argparse.ArgumentParser) -> None
    run(args: argparse.Namespace) -> None

and is registered in :data:`STAGES`.  Snakemake rules call the same commands,
so a stage run by hand and a stage run by the workflow are the same code.
Bad input raises :class:`pipeline.errors.InputError`; it is printed as one
line ``error: ...`` to stderr and to the ``--log`` file, and the command exits
with status 2.  Any other exception also goes into the ``--log`` file (with its
traceback) before Python prints it.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import logging
import os
import sys

from pipeline import __version__
from pipeline.errors import InputError
from pipeline.room import os_error_line
from pipeline.log import configure, log_to_file_only

# subcommand -> (module, one-line help).  Modules are imported lazily so that
# `orthosis --help` stays fast and a stage's heavy imports load only when used.
STAGES: dict[str, tuple[str, str]] = {}


def register(name: str, module: str, help_text: str) -> None:
    STAGES[name] = (module, help_text)


register("synthetic-arm", "reconstruction.synthetic.cli", "generate the bundled synthetic arm dataset")
register("check-config", "pipeline.check_config", "validate a config file and print it with defaults filled in")
register("reconstruct", "reconstruction.cli_reconstruct", "photos or a scan -> metric point cloud in the board frame")
register("landmarks", "reconstruction.cli_landmarks", "find base, wrist, thumb and fingers: the automatic crop and ellipse range")
register("crop", "reconstruction.cli_crop", "clean the cloud and crop base, fingers and thumb")
register("ellipses", "reconstruction.cli_ellipses", "fit the ellipse stack E to the cropped cloud")
register("design", "design.cli", "optimise a Yoshimura crease pattern around chosen ellipses")
register("sweep-shard", "design.sweep_cli", "evaluate one shard of the design-space grid")
register("sweep-gather", "design.sweep_cli_gather", "gather sweep shards, filter and select a design")
register("sweep-figures", "design.sweep_cli_figures", "draw the sweep's figures from the gathered table and selection")
register("stiffness", "fabrication.stiffness.cli",
         "the folded print on the arm as a CalculiX FE model: wrist stiffness, vents, crease FE")
register("fabricate", "fabrication.cli", "embody the crease pattern and write the multi-material 3MF")
register("coupon", "fabrication.coupon",
         "a small 3MF of test strips with the case's most demanding creases, to fold by hand first")
register("figure", "report.cli", "draw the report's figures and metric tables from stage outputs")
register("board", "reconstruction.board_print", "write the config's ChArUco board at 1:1 scale for printing")
register("studio", "studio.cli", "the case in the browser: change the design live, save its config, print it")


def _available() -> dict[str, tuple[str, str]]:
    """Stages whose module is present in this checkout."""
    out = {}
    for name, (module, help_text) in STAGES.items():
        if importlib.util.find_spec(module.rsplit(".", 1)[0]) is None:
            continue
        try:
            spec = importlib.util.find_spec(module)
        except ModuleNotFoundError:
            spec = None
        if spec is not None:
            out[name] = (module, help_text)
    return out


def _chosen_stage(argv: list[str]) -> str | None:
    """The stage named on the command line (the first word after the global options), or None."""
    skip = False
    for word in argv:
        if skip:
            skip = False
        elif word == "--log":
            skip = True                      # its value
        elif not word.startswith("-"):
            return word if word in STAGES else None
    return None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The command line; only the stage that runs is imported (another stage's imports, e.g. Open3D,
    cost seconds, and every sweep shard starts this command)."""
    parser = argparse.ArgumentParser(prog="orthosis", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"orthosis {__version__}")
    parser.add_argument("--log", default=None, help="also append log records to this file")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="stage", required=True, metavar="STAGE")
    chosen = _chosen_stage(sys.argv[1:] if argv is None else argv)
    for name, (module, help_text) in _available().items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == chosen:
            mod = importlib.import_module(module)
            mod.add_arguments(p)
            p.set_defaults(_module=mod)
    return parser


class one_blas_thread:
    """Every stage runs its BLAS on one thread, whoever starts it (Snakemake, a Slurm job, the studio,
    a shell): a BLAS with more threads sums in another order, and a result would differ in its last
    digits.  Several OpenBLAS copies load into one process (NumPy's, SciPy's, and OpenCV's, whose
    solvers use it), some only when a stage first imports them, so both mechanisms are needed:
    threadpoolctl limits the copies already loaded, and OPENBLAS_NUM_THREADS (read by an OpenBLAS when
    it loads) the ones loaded later.  The stages' parallel work runs in COLMAP, Open3D and OpenCV,
    which have their own threads.  A context manager; on exit both come back as they were."""

    def __enter__(self):
        import numpy  # noqa: F401  (its OpenBLAS is found once loaded)
        from threadpoolctl import threadpool_limits

        self._env = os.environ.get("OPENBLAS_NUM_THREADS")
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
        self._limits = threadpool_limits(limits=1, user_api="blas")
        return self

    def __exit__(self, *exc):
        self._limits.restore_original_limits()    # main() may run in a longer-lived process (tests)
        if self._env is None:
            os.environ.pop("OPENBLAS_NUM_THREADS", None)
        else:
            os.environ["OPENBLAS_NUM_THREADS"] = self._env
        return False


def main(argv: list[str] | None = None) -> int:
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    configure(args.log, logging.DEBUG if args.verbose else logging.INFO)
    try:
        with one_blas_thread():
            args._module.run(args)
    except InputError as exc:
        log_to_file_only(f"error: {exc}")
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        line = os_error_line(exc)       # a full disk, a read-only folder: the user's to fix, in one line
        if line is None:
            log_to_file_only(f"error: {args.stage} failed: {type(exc).__name__}: {exc}", exc_info=True)
            raise
        log_to_file_only(f"error: {line}")
        print(f"error: {line}", file=sys.stderr)
        return 2
    except Exception as exc:
        log_to_file_only(f"error: {args.stage} failed: {type(exc).__name__}: {' '.join(str(exc).split())}",
                         exc_info=True)
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
