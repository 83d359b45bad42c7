# Paper-like dive: 750 m, full-rate ADCP (15 s ensembles), up-looking, mode-1 internal
# tide (descent and ascent differ by up to ~10 cm/s). Unlisted fields keep the
# DiveScenario defaults, which are this scenario.
max_depth_m: 750.0           # m
ensemble_interval_s: 15.0    # s
adcp_orientation: up
ttw_scale: 1.1               # model TTW is 9 % slow
