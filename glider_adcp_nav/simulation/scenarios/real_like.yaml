# A mission that fools a window the way the sea did on the shared SG171 EKAMSAT dives
# (docs/method.md §12 compares the statistics): real-time subset, ~500 m, a flight model
# ~1.5x too slow, a strong surface-intensified current, and a surface windage/slip of
# ~20 cm/s that changes from one surfacing to the next, so the surface drift is 20-30
# cm/s away from the dive's submerged current.
base: realtime_subset
ttw_scale: 1.5                    # true TTW speed / model TTW speed
ttw_heading_offset_deg: 5.0       # deg, model direction minus true
surface_current_east_m_s: 0.30    # m/s
surface_current_north_m_s: -0.20  # m/s
deep_current_east_m_s: -0.02      # m/s
deep_current_north_m_s: 0.05      # m/s
shear_decay_depth_m: 60.0         # m
oscillation_mode: barotropic
oscillation_amplitude_m_s: 0.03   # m/s: dive-to-dive change of the current ~2-3 cm/s
surface_windage_east_m_s: -0.08   # m/s
surface_windage_north_m_s: 0.10   # m/s
surface_windage_std_m_s: 0.04     # m/s per surfacing
