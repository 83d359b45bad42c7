# Shallow dive with a down-looking ADCP (Puget Sound-like, as SG265): 150 m over a
# 170 m sea floor, strong barotropic tide, short surface intervals.
latitude_deg: 47.7
longitude_deg: -122.45
adcp_orientation: down
max_depth_m: 150.0                # m
seafloor_depth_m: 170.0           # m: cells near the floor are side-lobe contaminated
horizontal_ttw_speed_m_s: 0.27    # m/s
ensemble_interval_s: 15.0         # s
descent_gap_depth_m: 10.0         # m: a shallow dive cannot afford the 60 m gap
ascent_gap_depth_m: 3.0           # m
bottom_gap_s: 120.0               # s
bottom_turn_s: 120.0              # s
surface_before_s: 600.0           # s
surface_after_s: 600.0            # s
gps_fix_interval_s: 180.0         # s
surface_current_east_m_s: 0.20    # m/s
surface_current_north_m_s: -0.10  # m/s
deep_current_east_m_s: 0.05       # m/s
deep_current_north_m_s: 0.05      # m/s
shear_decay_depth_m: 30.0         # m
structure_amplitude_m_s: 0.04     # m/s
structure_wavelength_m: 120.0     # m
finestructure_max_wavelength_m: 100.0  # m
oscillation_mode: barotropic
oscillation_amplitude_m_s: 0.15   # m/s
oscillation_axis_deg: 10.0        # deg: along the channel
oscillation_ellipticity: 0.1
