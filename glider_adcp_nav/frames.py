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


def attitude_from_quaternion(x: float, y: float, z: float, w: float):
    """Inverse of `quaternion_from_attitude`: (yaw_rad, pitch_rad nose-up, roll_rad).

    Raises ValueError for a quaternion far from unit length (a corrupt message).
    """
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or abs(norm - 1.0) > 1e-3:
        raise ValueError(f"quaternion norm {norm!r} is not 1")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    sin_p = max(-1.0, min(1.0, 2 * (w * y - z * x)))
    pitch_flu = math.asin(sin_p)
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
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
