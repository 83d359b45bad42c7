# Deep dive (1000 m, ~6 h) through a strong barotropic tide: the current at a depth
# differs by ~10-20 cm/s between descent and ascent.
max_depth_m: 1000.0               # m
oscillation_mode: barotropic
oscillation_amplitude_m_s: 0.10   # m/s
oscillation_period_s: 44714.0     # s (M2)
oscillation_phase_deg: 90.0       # deg
oscillation_ellipticity: 0.3
structure_amplitude_m_s: 0.03     # m/s
