"""``orthosis studio``: the case in the browser, changed live (docs/studio.md).

    orthosis studio [--config my_case.yaml] [--port 8080] [--host 127.0.0.1] [--cloud-points 20000]

Serves a local web app and prints its URL; it binds to 127.0.0.1 unless --host says
otherwise, and loads nothing from outside the machine.  Results are the workflow's own
(results/{case}/ under the working folder); stages still missing run first, with progress.
"""

from __future__ import annotations

import argparse
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default="configs/config.yaml", help="the case's config (YAML)")
    parser.add_argument("--port", type=int, default=8080, help="port to serve on (default 8080)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind (default 127.0.0.1: this machine only)")
    parser.add_argument("--workdir", default=".", help="where results/{case}/ lives (default: here)")
    parser.add_argument("--save", default=None, help="default path of Save (default: <config>.studio.yaml)")
    parser.add_argument("--cores", type=int, default=2, help="cores for stages the case still lacks")
    parser.add_argument("--cloud-points", type=int, default=None,
                        help="points of the cloud drawn (default 20000; more cost frame time without a GPU)")


def run(args: argparse.Namespace) -> None:
    from pipeline.errors import InputError
    from studio.app import CLOUD_POINTS, Studio

    if not 0 < args.port < 65536:
        raise InputError(f"--port: {args.port} is not accepted; expected a port from 1 to 65535")
    cloud_points = CLOUD_POINTS if args.cloud_points is None else args.cloud_points
    if cloud_points < 1:
        raise InputError(f"--cloud-points: {cloud_points} is not accepted; expected a positive number of points")
    try:
        studio = Studio(args.config, args.workdir, host=args.host, port=args.port, cores=args.cores,
                        save_path=args.save, cloud_points=cloud_points)
    except OSError as exc:
        raise InputError(f"--port: cannot serve on {args.host}:{args.port} ({exc.strerror or exc}); expected a "
                         "free port (--port)") from None
    print(f"orthosis studio: {studio.url}  (Ctrl-C stops it)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        studio.stop()
