"""Angle and frame conversions: the one place compass degrees meet ENU radians.

- Compass heading: degrees clockwise from north (true north unless stated otherwise).
- ENU yaw (REP-103): radians counter-clockwise from east. ``yaw = pi/2 - heading``.
- Body frame (REP-103): x forward, y left (port), z up. A rotation about +y is nose
  *down*, so the glider's nose-up ``pitch_rad`` enters the quaternion with its sign
  flipped; a rotation about +x is starboard wing down, which is ``roll_rad``.
- Orientation quaternion (x, y, z, w) of base_link in map:
  ``R = Rz(yaw) @ Ry(-pitch) @ Rx(roll)``.
"""

from __future__ import annotations

import math

import numpy as np


def heading_deg_to_yaw_rad(heading_deg):
    """Compass heading (deg clockwise from north) to ENU yaw (rad, CCW from east),
    wrapped to [-pi, pi]."""
    yaw = np.pi / 2 - np.radians(heading_deg)
    return np.remainder(yaw + np.pi, 2 * np.pi) - np.pi


def yaw_rad_to_heading_deg(yaw_rad):
    """ENU yaw (rad) to compass heading (deg clockwise from north) in [0, 360)."""
    return np.remainder(90.0 - np.degrees(yaw_rad), 360.0)


def quaternion_from_attitude(yaw_rad: float, pitch_rad: float, roll_rad: float):
    """(x, y, z, w) quaternion of the body (FLU) in ENU for nose-up pitch."""
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    cp, sp = math.cos(-pitch_rad / 2), math.sin(-pitch_rad / 2)
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    w = cy * cp * cr + sy * sp * sr
    x = cy * cp * sr - sy * sp * cr
    y = cy * sp * cr + sy * cp * sr
    z = sy * cp * cr - cy * sp * sr
    return (x, y, z, w)


#: Largest |norm - 1| of a quaternion taken as a rotation (beyond: a corrupt message).
QUATERNION_NORM_TOLERANCE = 1e-3


def attitude_from_quaternion(x: float, y: float, z: float, w: float):
    """Inverse of `quaternion_from_attitude`: (yaw_rad, pitch_rad nose-up, roll_rad).

    Raises ValueError for a quaternion far from unit length (a corrupt message).
    The arithmetic is that of `attitudes_from_quaternions` (one code path, so a bag read
    message by message and one read vectorised give the same bits).
    """
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ValueError(f"quaternion norm {norm!r} is not 1")
    yaw, pitch, roll = attitudes_from_quaternions(*(np.array([c], dtype=float)
                                                    for c in (x, y, z, w)))
    return float(yaw[0]), float(pitch[0]), float(roll[0])


def unit_quaternions(x, y, z, w) -> np.ndarray:
    """(n,) bool: the quaternions `attitude_from_quaternion` accepts (finite, unit)."""
    with np.errstate(invalid="ignore", over="ignore"):
        norm = np.sqrt(x * x + y * y + z * z + w * w)
        return np.isfinite(norm) & (np.abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE)


def attitudes_from_quaternions(x, y, z, w):
    """`attitude_from_quaternion` of (n,) arrays of unit quaternions (check them with
    `unit_quaternions` first): (yaw_rad, pitch_rad nose-up, roll_rad) arrays."""
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch_flu = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return yaw, -pitch_flu, roll


def rotation_matrix_from_attitude(yaw_rad: float, pitch_rad: float, roll_rad: float):
    """(3, 3) matrix taking body (FLU) vectors to ENU."""
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    cp, sp = math.cos(-pitch_rad), math.sin(-pitch_rad)
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx
