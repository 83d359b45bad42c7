"""Pressure <-> depth (UNESCO 1983, Fofonoff & Millard), the one conversion used.

Pressures are sea pressure in dbar (absolute minus one atmosphere); depths m positive
down. Good to ~0.1 m over the glider range.
"""

from __future__ import annotations

import numpy as np

PA_PER_DBAR = 1.0e4


def _gravity(latitude_deg, pressure_dbar):
    x = np.sin(np.radians(latitude_deg)) ** 2
    return 9.780318 * (1.0 + (5.2788e-3 + 2.36e-5 * x) * x) + 1.092e-6 * pressure_dbar


def depth_from_pressure(pressure_dbar, latitude_deg):
    """Depth (m, positive down) from sea pressure (dbar)."""
    p = np.asarray(pressure_dbar, dtype=float)
    num = (((-1.82e-15 * p + 2.279e-10) * p - 2.2512e-5) * p + 9.72659) * p
    return num / _gravity(latitude_deg, p)


def pressure_from_depth(depth_m, latitude_deg):
    """Sea pressure (dbar) from depth (m), inverting `depth_from_pressure` by Newton."""
    z = np.asarray(depth_m, dtype=float)
    p = z * 1.0
    for _ in range(6):
        h = 1e-3
        f = depth_from_pressure(p, latitude_deg) - z
        df = (depth_from_pressure(p + h, latitude_deg)
              - depth_from_pressure(p - h, latitude_deg)) / (2 * h)
        p = p - f / df
    return p
