"""The vibration rack: keypoints, edge groups, frames and default dimensions.

This module is ``shared/design/RACK_GEOMETRY.md`` in code; every other part of
vibrack (simulator labels, detector data sets, geometry, monitoring) takes its
keypoint names, indices, edge groups and default dimensions from here.

Conventions
-----------
* Keypoint index ``i`` (0-based) is paper point ``i + 1``.
* Rack frame (right-handed, metres): origin on the rotation axis at the centre of
  the top face, ``x_r`` along the rows (3 -> 4), ``y_r`` across the rack (3 -> 6),
  ``z_r`` up.
* Mount frame: ``x_m`` along 1 -> 2 (horizontal), ``z_m`` up.  The rack angle
  theta rotates ``x_m`` onto ``x_r`` about ``z_m``, counter-clockwise seen from
  above, reported in (-90 deg, +90 deg].
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

NUM_KEYPOINTS = 10


class Keypoint(IntEnum):
    """0-based keypoint indices (paper number = index + 1)."""

    REF_LEFT = 0
    REF_RIGHT = 1
    TOP_NEAR_LEFT = 2
    TOP_NEAR_RIGHT = 3
    TOP_FAR_RIGHT = 4
    TOP_FAR_LEFT = 5
    BOTTOM_NEAR_LEFT = 6
    BOTTOM_NEAR_RIGHT = 7
    BOTTOM_FAR_RIGHT = 8
    BOTTOM_FAR_LEFT = 9


KEYPOINT_NAMES: tuple[str, ...] = tuple(k.name.lower() for k in Keypoint)

#: indices of the eight cuboid vertices (points 3..10)
CUBOID_KEYPOINTS: tuple[int, ...] = tuple(range(2, 10))
#: indices of the mount reference points (points 1, 2)
REFERENCE_KEYPOINTS: tuple[int, ...] = (0, 1)


def _edges(*pairs: tuple[int, int]) -> tuple[tuple[int, int], ...]:
    """Paper-numbered point pairs -> 0-based index pairs."""
    return tuple((a - 1, b - 1) for a, b in pairs)


#: VP B, direction x_r (along the rows); each edge oriented along +x_r
EDGES_B = _edges((3, 4), (6, 5), (7, 8), (10, 9))
#: VP A, direction y_r (across the rack); each edge oriented along +y_r
EDGES_A = _edges((3, 6), (4, 5), (7, 10), (8, 9))
#: VP C, direction z_r; each edge oriented *upwards* (bottom -> top junction)
EDGES_C = _edges((7, 3), (8, 4), (9, 5), (10, 6))
#: the reference line 1 -> 2 (direction x_m)
EDGE_REFERENCE = _edges((1, 2))[0]

#: edge groups in the order of the rack-frame axes x_r, y_r, z_r
EDGE_GROUPS: dict[str, tuple[tuple[int, int], ...]] = {"B": EDGES_B, "A": EDGES_A, "C": EDGES_C}

#: the two edges per VP that the paper's recipe uses (Section 3.1.4: 3-4 and 6-5
#: share B; we take the top-face edges for A and the near uprights for C, the ones a
#: cab camera sees best)
PAPER_EDGES: dict[str, tuple[tuple[int, int], ...]] = {
    "B": _edges((3, 4), (6, 5)),
    "A": _edges((3, 6), (4, 5)),
    "C": _edges((7, 3), (8, 4)),
}

#: skeleton for drawing (0-based): the 12 cuboid edges and the reference line
SKELETON: tuple[tuple[int, int], ...] = EDGES_B + EDGES_A + EDGES_C + (EDGE_REFERENCE,)

#: horizontal-flip permutation for data sets: the rack is 180-degree symmetric, so a
#: mirrored image of a rack is labelled by swapping left and right.
FLIP_IDX: tuple[int, ...] = (1, 0, 3, 2, 5, 4, 7, 6, 9, 8)

#: OKS sigmas per keypoint (COCO's convention: the label spread as a fraction of the
#: object scale).  Frame corners are sharp features, like COCO's eyes/ears (0.025-0.035)
#: but on a larger, thinner object; the mount points are marks on a plate, less sharp.
KPT_OKS_SIGMAS: tuple[float, ...] = (0.05, 0.05) + (0.035,) * 4 + (0.04,) * 4


@dataclass(frozen=True)
class RackDimensions:
    """Rack dimensions in metres (defaults from RACK_GEOMETRY.md).

    ``length_m`` L between the outermost rods along a row, ``width_m`` W between the
    two rows, ``height_m`` H of the frame between upper and lower junctions; the mount
    reference points 1-2 are ``ref_separation_m`` apart, centred on the rotation
    axis, ``ref_height_m`` above the top face.
    """

    length_m: float = 1.6
    width_m: float = 0.6
    height_m: float = 0.35
    ref_separation_m: float = 0.5
    ref_height_m: float = 0.3
    rods_per_row: int = 3
    rod_diameter_m: float = 0.15
    rod_length_m: float = 1.0

    def __post_init__(self) -> None:
        for name in ("length_m", "width_m", "height_m", "ref_separation_m"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"rack dimension {name} must be a positive number, got {value!r}")
        if self.rods_per_row < 2:
            raise ValueError(f"rods_per_row must be at least 2, got {self.rods_per_row}")

    def cuboid_points_rack(self) -> np.ndarray:
        """Keypoints 3..10 in the rack frame, shape (8, 3), metres."""
        hl, hw, h = self.length_m / 2, self.width_m / 2, self.height_m
        top = np.array([[-hl, -hw, 0.0], [hl, -hw, 0.0], [hl, hw, 0.0], [-hl, hw, 0.0]])
        bottom = top - np.array([0.0, 0.0, h])
        return np.vstack([top, bottom])

    def reference_points_rack(self, rack_angle_deg: float) -> np.ndarray:
        """Keypoints 1, 2 in the rack frame for a rack angle theta, shape (2, 3), metres.

        The mount frame is the rack frame turned by -theta about z, so the mount
        points (-s/2, 0, h) and (+s/2, 0, h) map to Rz(-theta) @ p.
        """
        s, h = self.ref_separation_m / 2, self.ref_height_m
        mount = np.array([[-s, 0.0, h], [s, 0.0, h]])
        return mount @ rot_z(-np.deg2rad(rack_angle_deg)).T

    def keypoints_rack(self, rack_angle_deg: float) -> np.ndarray:
        """All 10 keypoints in the rack frame, index order, shape (10, 3), metres."""
        return np.vstack([self.reference_points_rack(rack_angle_deg), self.cuboid_points_rack()])

    def rod_offsets_rack(self) -> np.ndarray:
        """Rod axis positions (x, y) on the top face, shape (2 * rods_per_row, 2), metres.

        Row -W/2 first, then row +W/2, each from -L/2 to +L/2.
        """
        xs = np.linspace(-self.length_m / 2, self.length_m / 2, self.rods_per_row)
        rows = [
            np.column_stack([xs, np.full_like(xs, y)])
            for y in (-self.width_m / 2, self.width_m / 2)
        ]
        return np.vstack(rows)


DEFAULT_RACK = RackDimensions()


def rot_z(angle_rad: float) -> np.ndarray:
    """Rotation matrix about +z by ``angle_rad`` (right-hand rule), shape (3, 3)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
