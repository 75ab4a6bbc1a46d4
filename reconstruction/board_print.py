"""Write the config's ChArUco board as a 1:1 SVG for printing, with a check length.

The SVG is pure vector: black chessboard squares and the marker cells, placed
from OpenCV's own board definition (``CharucoBoard.getObjPoints`` and the
dictionary's bit patterns), so what prints is exactly what the detector
expects.  A 100 mm check bar lets the user verify the printer did not scale
the page (print at "actual size"); measure it and one square before use.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline.config import load_config
from pipeline.errors import InputError
from pipeline.io import write_text
from pipeline.log import get_logger
from reconstruction.board import BoardSpec, aruco_dictionary, make_charuco_board

log = get_logger("board")

CHECK_BAR_MM = 100.0
PAGE_MARGIN_MM = 10.0
CAPTION_HEIGHT_MM = 22.0


@dataclass(frozen=True)
class Rect:
    """An axis-aligned black rectangle in page mm (x right, y down, origin top-left of the chessboard)."""

    x_mm: float
    y_mm: float
    w_mm: float
    h_mm: float


def black_squares(board: cv2.aruco.CharucoBoard, spec: BoardSpec) -> list[Rect]:
    """Black chessboard squares, read off ``generateImage`` so the colouring follows OpenCV.

    A square is sampled near its corner, inside the square but outside its
    (centred, smaller) marker, so the marker does not disturb the sample.
    """
    px_per_square = 100
    image = board.generateImage((spec.squares_x * px_per_square, spec.squares_y * px_per_square), marginSize=0)
    inset = (1.0 - spec.marker_mm / spec.square_mm) / 4.0
    offset_px = max(1, int(inset * px_per_square))
    rows, cols = np.mgrid[0:spec.squares_y, 0:spec.squares_x]
    samples = image[rows * px_per_square + offset_px, cols * px_per_square + offset_px]
    return [Rect(c * spec.square_mm, r * spec.square_mm, spec.square_mm, spec.square_mm)
            for r, c in zip(*np.nonzero(samples < 128))]


def marker_cells(board: cv2.aruco.CharucoBoard, spec: BoardSpec) -> list[Rect]:
    """Black cells of every marker (border included), in page mm."""
    dictionary = aruco_dictionary(spec.dictionary)
    cells_per_side = dictionary.markerSize + 2
    cell_mm = spec.marker_mm / cells_per_side
    rects = []
    for marker_id, corners in zip(np.asarray(board.getIds()).ravel(), board.getObjPoints()):
        top_left = np.asarray(corners, dtype=np.float64).reshape(-1, 3)[:, :2].min(axis=0)
        bits = cv2.aruco.generateImageMarker(dictionary, int(marker_id), cells_per_side)
        for r, c in zip(*np.nonzero(bits < 128)):
            rects.append(Rect(top_left[0] + c * cell_mm, top_left[1] + r * cell_mm, cell_mm, cell_mm))
    return rects


def board_rects(spec: BoardSpec) -> list[Rect]:
    """All black rectangles of the board, in page mm relative to the chessboard's top-left corner."""
    board = make_charuco_board(spec)
    return black_squares(board, spec) + marker_cells(board, spec)


def board_svg(spec: BoardSpec) -> str:
    """The board as an SVG document at 1:1 scale (width/height in mm, viewBox in mm)."""
    width = spec.width_mm + 2 * PAGE_MARGIN_MM
    height = spec.height_mm + 2 * PAGE_MARGIN_MM + CAPTION_HEIGHT_MM
    ox, oy = PAGE_MARGIN_MM, PAGE_MARGIN_MM

    def fmt(v: float) -> str:
        return f"{v:.4f}".rstrip("0").rstrip(".")

    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{fmt(width)}mm" height="{fmt(height)}mm" '
        f'viewBox="0 0 {fmt(width)} {fmt(height)}" shape-rendering="crispEdges">',
        f'<title>ChArUco board {spec.dictionary} {spec.squares_x}x{spec.squares_y}, '
        f'squares {fmt(spec.square_mm)} mm, markers {fmt(spec.marker_mm)} mm</title>',
        f'<rect x="0" y="0" width="{fmt(width)}" height="{fmt(height)}" fill="white"/>',
        f'<g id="board" fill="black" transform="translate({fmt(ox)} {fmt(oy)})">',
    ]
    parts += [f'<rect x="{fmt(r.x_mm)}" y="{fmt(r.y_mm)}" width="{fmt(r.w_mm)}" height="{fmt(r.h_mm)}"/>'
              for r in board_rects(spec)]
    parts.append("</g>")
    bar_y = oy + spec.height_mm + 8.0
    parts += [
        '<g id="check-length" stroke="black" stroke-width="0.3" fill="none">',
        f'<line x1="{fmt(ox)}" y1="{fmt(bar_y)}" x2="{fmt(ox + CHECK_BAR_MM)}" y2="{fmt(bar_y)}"/>',
        *[f'<line x1="{fmt(ox + t)}" y1="{fmt(bar_y - (3 if t % 50 == 0 else 1.5))}" x2="{fmt(ox + t)}" '
          f'y2="{fmt(bar_y)}"/>' for t in range(0, int(CHECK_BAR_MM) + 1, 10)],
        "</g>",
        f'<text x="{fmt(ox)}" y="{fmt(bar_y + 6)}" font-family="sans-serif" font-size="3.5">'
        f'Check: this bar must measure {fmt(CHECK_BAR_MM)} mm and each square {fmt(spec.square_mm)} mm. '
        f'Print at actual size (100 %, no fit-to-page).</text>',
        f'<text x="{fmt(ox)}" y="{fmt(bar_y + 11)}" font-family="sans-serif" font-size="3.5">'
        f'{spec.dictionary}, {spec.squares_x} x {spec.squares_y} squares, marker {fmt(spec.marker_mm)} mm. '
        f'World frame: origin at the chessboard centre, x to the right, y up the page, z out of the paper.</text>',
        "</svg>",
    ]
    return "\n".join(parts) + "\n"


def write_board_svg(spec: BoardSpec, out_path: str | Path) -> Path:
    """Write :func:`board_svg` atomically to ``out_path`` (must end in .svg)."""
    out_path = Path(out_path)
    if out_path.suffix.lower() != ".svg":
        raise InputError(f"{out_path}: the board is written as SVG; expected a path ending in .svg")
    write_text(out_path, board_svg(spec))
    log.info("wrote %s (%.0f x %.0f mm chessboard); print at 100 %% and check the 100 mm bar",
             out_path, spec.width_mm, spec.height_mm)
    return out_path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default="configs/config.yaml", help="case config whose board to print")
    parser.add_argument("--out", default="board.svg", help="output SVG path")


def run(args: argparse.Namespace) -> None:
    config = load_config(args.config)
    write_board_svg(BoardSpec.from_dict(config["board"]), args.out)
