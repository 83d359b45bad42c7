# Real-time subset dive whose flight model is badly calibrated, as on the EKAMSAT
# dives: the model TTW speed is ~1.6x too slow and its direction is 6 deg off.
base: realtime_subset
ttw_scale: 1.6                    # true TTW speed / model TTW speed
ttw_heading_offset_deg: 6.0       # deg, model direction minus true
