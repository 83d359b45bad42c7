# Real-time subset dive whose flight-model error differs between the legs (the model
# was tuned for one pitch): 35 % slow on the descent, 10 % slow on the ascent.
base: realtime_subset
ttw_scale: 1.35                   # true TTW speed / model TTW speed, descent
ascent_ttw_scale: 1.1             # the same after the deepest point
