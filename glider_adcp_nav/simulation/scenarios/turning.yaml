# Paper-like dive that turns: 20 deg/h steady turn plus a 90 deg change at the bottom.
base: paper_like
heading_turn_rate_deg_per_h: 20.0   # deg/h (clockwise)
ascent_heading_change_deg: 90.0     # deg
