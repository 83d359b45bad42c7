"""The true ocean current u_o(z, t) of a simulated dive: vertical structure + time variation.

u_o(z, t) = mean(z)                                        (surface-intensified shear)
          + A_s sin(2 pi z / L_s + phi_s) [1, sin-shifted]  (large vertical structure)
          + sum_k a_k sin(m_k z + phi_k)                    (seeded random fine structure)
          + mode(z) * ellipse(t)                            (tidal / inertial oscillation)
          + exp(-z / D) * A_v [cos, sin](2 pi t / P_v)      (slow rotation over days)

with mean(z) = deep + (surface - deep) exp(-z / D). The oscillation's vertical structure
`mode(z)` is 1 (barotropic) or cos(pi z / H) (mode 1), so the descent and ascent of one
dive see different currents at the same depth. Time is absolute (s since epoch), so the
field is continuous across the dives of a mission.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scenario import DiveScenario


@dataclass(frozen=True, eq=False)
class CurrentField:
    """Parameters of u_o(z, t); call `velocity(depth_m, time_s)`.

    Angles in radians, ENU (east, north) vector components, m/s, m, s.
    The fine-structure arrays (k components) hold vertical wavenumbers (rad/m),
    east and north amplitudes (m/s) and phases (rad).
    """

    surface_east_m_s: float
    surface_north_m_s: float
    deep_east_m_s: float
    deep_north_m_s: float
    shear_decay_depth_m: float
    structure_amplitude_m_s: float
    structure_wavelength_m: float
    structure_phase_rad: float
    fine_wavenumber_rad_m: np.ndarray
    fine_amplitude_east_m_s: np.ndarray
    fine_amplitude_north_m_s: np.ndarray
    fine_phase_east_rad: np.ndarray
    fine_phase_north_rad: np.ndarray
    oscillation_amplitude_m_s: float
    oscillation_period_s: float
    oscillation_phase_rad: float
    oscillation_axis_yaw_rad: float
    oscillation_ellipticity: float
    oscillation_barotropic: bool
    oscillation_mode_depth_m: float
    slow_amplitude_m_s: float
    slow_period_s: float

    #: names of the scalar parameters (for file writers)
    SCALARS = ("surface_east_m_s", "surface_north_m_s", "deep_east_m_s", "deep_north_m_s",
               "shear_decay_depth_m", "structure_amplitude_m_s", "structure_wavelength_m",
               "structure_phase_rad", "oscillation_amplitude_m_s", "oscillation_period_s",
               "oscillation_phase_rad", "oscillation_axis_yaw_rad", "oscillation_ellipticity",
               "oscillation_mode_depth_m", "slow_amplitude_m_s", "slow_period_s")
    ARRAYS = ("fine_wavenumber_rad_m", "fine_amplitude_east_m_s", "fine_amplitude_north_m_s",
              "fine_phase_east_rad", "fine_phase_north_rad")

    def __post_init__(self):
        for name in self.ARRAYS:
            a = np.array(getattr(self, name), dtype=float).reshape(-1)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "oscillation_barotropic", bool(self.oscillation_barotropic))

    @classmethod
    def from_scenario(cls, s: DiveScenario, rng: np.random.Generator) -> CurrentField:
        """The field of scenario `s`; `rng` draws the fine structure."""
        k = s.finestructure_components
        wavelength = np.exp(rng.uniform(math.log(s.finestructure_min_wavelength_m),
                                        math.log(s.finestructure_max_wavelength_m), size=k))
        # a red spectrum (amplitude ~ wavelength^0.5) scaled to the requested total rms:
        # the rms of a sum of sinusoids with amplitudes a_k is sqrt(sum a_k^2 / 2).
        weight = np.sqrt(wavelength)
        amp = weight * (s.finestructure_amplitude_m_s * math.sqrt(2.0)
                        / max(np.sqrt(np.sum(weight ** 2)), 1e-300)) if k else weight
        return cls(
            surface_east_m_s=s.surface_current_east_m_s,
            surface_north_m_s=s.surface_current_north_m_s,
            deep_east_m_s=s.deep_current_east_m_s, deep_north_m_s=s.deep_current_north_m_s,
            shear_decay_depth_m=s.shear_decay_depth_m,
            structure_amplitude_m_s=s.structure_amplitude_m_s,
            structure_wavelength_m=s.structure_wavelength_m,
            structure_phase_rad=math.radians(s.structure_phase_deg),
            fine_wavenumber_rad_m=2 * np.pi / wavelength,
            fine_amplitude_east_m_s=amp * rng.choice([-1.0, 1.0], size=k),
            fine_amplitude_north_m_s=amp * rng.choice([-1.0, 1.0], size=k),
            fine_phase_east_rad=rng.uniform(0, 2 * np.pi, size=k),
            fine_phase_north_rad=rng.uniform(0, 2 * np.pi, size=k),
            oscillation_amplitude_m_s=s.oscillation_amplitude_m_s,
            oscillation_period_s=s.oscillation_period_s,
            oscillation_phase_rad=math.radians(s.oscillation_phase_deg),
            oscillation_axis_yaw_rad=math.pi / 2 - math.radians(s.oscillation_axis_deg),
            oscillation_ellipticity=s.oscillation_ellipticity,
            oscillation_barotropic=s.oscillation_mode == "barotropic",
            oscillation_mode_depth_m=s.oscillation_mode_depth_m,
            slow_amplitude_m_s=s.slow_variation_amplitude_m_s,
            slow_period_s=s.slow_variation_period_s)

    def velocity(self, depth_m, time_s):
        """(east, north) ocean velocity, m/s, at `depth_m` (m, positive down) and `time_s`
        (s since epoch); the two inputs broadcast against each other."""
        z = np.asarray(depth_m, dtype=float)
        t = np.asarray(time_s, dtype=float)
        z, t = np.broadcast_arrays(z, t)
        decay = np.exp(-np.maximum(z, 0.0) / self.shear_decay_depth_m)
        u = self.deep_east_m_s + (self.surface_east_m_s - self.deep_east_m_s) * decay
        v = self.deep_north_m_s + (self.surface_north_m_s - self.deep_north_m_s) * decay
        arg = 2 * np.pi * z / self.structure_wavelength_m + self.structure_phase_rad
        u = u + self.structure_amplitude_m_s * np.sin(arg)
        v = v + self.structure_amplitude_m_s * np.sin(arg + np.pi / 3)
        if self.fine_wavenumber_rad_m.size:
            phase = z[..., None] * self.fine_wavenumber_rad_m
            u = u + np.sum(self.fine_amplitude_east_m_s
                           * np.sin(phase + self.fine_phase_east_rad), axis=-1)
            v = v + np.sum(self.fine_amplitude_north_m_s
                           * np.sin(phase + self.fine_phase_north_rad), axis=-1)
        osc_u, osc_v = self._oscillation(t)
        mode = 1.0 if self.oscillation_barotropic else np.cos(
            np.pi * z / self.oscillation_mode_depth_m)
        u = u + mode * osc_u
        v = v + mode * osc_v
        theta = 2 * np.pi * t / self.slow_period_s
        u = u + self.slow_amplitude_m_s * decay * np.cos(theta)
        v = v + self.slow_amplitude_m_s * decay * np.sin(theta)
        return u, v

    def _oscillation(self, t):
        """Ellipse in time: major axis along `oscillation_axis_yaw_rad`; positive
        ellipticity rotates clockwise (as inertial motions in the northern hemisphere)."""
        phase = 2 * np.pi * t / self.oscillation_period_s + self.oscillation_phase_rad
        major = self.oscillation_amplitude_m_s * np.cos(phase)
        minor = -self.oscillation_ellipticity * self.oscillation_amplitude_m_s * np.sin(phase)
        ca, sa = math.cos(self.oscillation_axis_yaw_rad), math.sin(self.oscillation_axis_yaw_rad)
        return ca * major - sa * minor, sa * major + ca * minor

    # --- serialisation -------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Scalars as floats, arrays as lists, `oscillation_barotropic` as bool."""
        out = {name: float(getattr(self, name)) for name in self.SCALARS}
        out.update({name: getattr(self, name).tolist() for name in self.ARRAYS})
        out["oscillation_barotropic"] = self.oscillation_barotropic
        return out

    @classmethod
    def from_dict(cls, d) -> CurrentField:
        return cls(**{name: d[name] for name in cls.SCALARS + cls.ARRAYS
                      + ("oscillation_barotropic",)})
