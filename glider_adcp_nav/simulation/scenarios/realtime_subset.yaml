# Real-time subset as sent over Iridium (like the SG171 EKAMSAT dives): ~500 m in about
# 2 h, one ensemble every 60 s, 15 cells of 2 m, up-looking.
max_depth_m: 500.0                # m
descent_speed_m_s: 0.15           # m/s
ascent_speed_m_s: 0.15            # m/s
horizontal_ttw_speed_m_s: 0.28    # m/s
ensemble_interval_s: 60.0         # s
ttw_scale: 1.25                   # model TTW is 20 % slow
cell_noise_m_s: 0.02              # m/s: cell-to-cell differences of the SG171 files
surface_before_s: 720.0           # s
surface_after_s: 720.0            # s
gps_fix_interval_s: 240.0         # s
