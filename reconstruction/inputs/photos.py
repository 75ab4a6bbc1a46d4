"""Photos of the arm on the ChArUco board (``input.photos``, a folder): COLMAP structure from
motion, the board's scale and frame, a dense cloud (reconstruction.reconstruct)."""

from __future__ import annotations

from reconstruction.inputs import InputKind


def reconstruct(source, stage, inputs, board, options) -> dict:
    from reconstruction.reconstruct import reconstruct_photos

    return reconstruct_photos(source, stage, inputs, board, options)


INPUT = InputKind(name="photos", label="photos", source_key="photos", order=0, reconstruct=reconstruct)
