# Strong near-surface jet over a weak deep flow, with sharp vertical structure: a hard
# test of depth resolution and of the descent gap above 60 m.
max_depth_m: 750.0                # m
surface_current_east_m_s: 0.45    # m/s
surface_current_north_m_s: 0.15   # m/s
deep_current_east_m_s: -0.05      # m/s
deep_current_north_m_s: 0.02      # m/s
shear_decay_depth_m: 60.0         # m
structure_amplitude_m_s: 0.12     # m/s
structure_wavelength_m: 200.0     # m
finestructure_amplitude_m_s: 0.03 # m/s
