# Real-time subset dive whose ADCP earth-frame velocities were not corrected for the
# magnetic declination (as in the Seaglider ENU files: ADCP heading and the glider's
# true heading differ by 3-10 deg): every ADCP velocity is rotated by 6 deg clockwise.
base: realtime_subset
adcp_heading_offset_deg: 6.0      # deg, compass sense (clockwise)
