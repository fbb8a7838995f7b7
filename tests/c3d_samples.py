"""C3D files the tests build, for what no shared file has."""

from __future__ import annotations

from typing import TYPE_CHECKING

import ezc3d
import numpy as np

if TYPE_CHECKING:
    from pathlib import Path


def rotation_file(path: Path, *, ratio: int) -> np.ndarray:
    """Write a C3D file of 2 segments with ezc3d, one pose invalid; its (4, 4, 2, F ratio) poses."""
    rng = np.random.default_rng(ratio)
    frames, segments = 6, 2
    c3d_file = ezc3d.c3d()
    c3d_file['parameters']['POINT']['RATE']['value'] = [100]
    c3d_file['parameters']['POINT']['LABELS']['value'] = ('a', 'b')
    c3d_file.add_parameter('POINT', 'UNITS', ['mm'])
    points = rng.normal(size=(4, 2, frames)) * 1000
    points[3] = 1
    c3d_file['data']['points'] = points
    axes, _ = np.linalg.qr(rng.normal(size=(segments, frames * ratio, 3, 3)))
    poses = np.zeros((4, 4, segments, frames * ratio))
    poses[:3, :3] = axes.transpose(2, 3, 0, 1)
    poses[:3, 3] = rng.normal(size=(3, segments, frames * ratio)) * 1000
    poses[3, 3] = 1
    poses[:, :, 1, 3] = np.nan  # written with a negative reliability
    c3d_file['data']['rotations'] = poses
    c3d_file.add_parameter('ROTATION', 'LABELS', ['pelvis', 'thigh'])
    c3d_file.write(str(path))
    return poses
