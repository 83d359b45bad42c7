"""WGS84 latitude/longitude <-> local ENU tangent plane around a datum.

A glider dive spans a few km, so a local tangent plane with the WGS84 meridional and
prime-vertical radii of curvature at the datum is accurate to well under a metre over
10 km (the error grows with the square of the distance); that is far below GPS error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ValidationError

_WGS84_A_M = 6378137.0
_WGS84_E2 = 6.69437999014e-3


@dataclass(frozen=True)
class LocalTangentPlane:
    """ENU plane anchored at (`datum_latitude_deg`, `datum_longitude_deg`)."""

    datum_latitude_deg: float
    datum_longitude_deg: float

    def __post_init__(self):
        if not (math.isfinite(self.datum_latitude_deg) and abs(self.datum_latitude_deg) < 89.0):
            raise ValidationError("LocalTangentPlane.datum_latitude_deg",
                                  f"{self.datum_latitude_deg!r} must be finite and within 89 deg "
                                  "of the equator")
        if not (math.isfinite(self.datum_longitude_deg)
                and -180.0 <= self.datum_longitude_deg <= 180.0):
            raise ValidationError("LocalTangentPlane.datum_longitude_deg",
                                  f"{self.datum_longitude_deg!r} must be in [-180, 180]")

    @property
    def _radii_m(self) -> tuple[float, float]:
        s = math.sin(math.radians(self.datum_latitude_deg))
        d = 1.0 - _WGS84_E2 * s * s
        meridional = _WGS84_A_M * (1.0 - _WGS84_E2) / d ** 1.5
        prime_vertical = _WGS84_A_M / math.sqrt(d)
        return meridional, prime_vertical * math.cos(math.radians(self.datum_latitude_deg))

    def to_enu(self, latitude_deg, longitude_deg):
        """(east_m, north_m) of the given point(s) from the datum."""
        m, p = self._radii_m
        dlon = np.remainder(np.asarray(longitude_deg) - self.datum_longitude_deg + 180.0,
                            360.0) - 180.0
        east = np.radians(dlon) * p
        north = np.radians(np.asarray(latitude_deg) - self.datum_latitude_deg) * m
        return east, north

    def to_geodetic(self, east_m, north_m):
        """(latitude_deg, longitude_deg) of the given ENU point(s)."""
        m, p = self._radii_m
        lat = self.datum_latitude_deg + np.degrees(np.asarray(north_m) / m)
        lon = self.datum_longitude_deg + np.degrees(np.asarray(east_m) / p)
        lon = np.remainder(lon + 180.0, 360.0) - 180.0
        return lat, lon
