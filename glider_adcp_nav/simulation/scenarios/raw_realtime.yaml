# The real-time subset as it comes off the instrument, before quality control: cells
# beyond the usable range are kept (noisy, low quality) and outliers are more frequent.
# For testing QC (glider_adcp_nav.qc) upstream of the estimators.
base: realtime_subset
beyond_range_noise_m_s: 0.3       # m/s extra noise on the cells beyond the usable range
outlier_probability: 0.01
