# postdive_node parameters (end-of-dive inverse and smoother)
#
# Generated from the config dataclasses (the only copy of each default) by
#   python -m glider_adcp_nav.nodes.params
# Every value below is the default; edit a copy for a vehicle. Use with
#   ros2 run glider_adcp_nav <node> --ros-args --params-file <this file>
/**/postdive:
  ros__parameters:
    # --- PostDiveNodeConfig ---
    # latitude of the map-frame origin; NaN = the first GPS fix seen (estimator) or the
    # `datum` topic (post-dive) [deg]. Default: .nan
    datum_latitude_deg: .nan
    # longitude of the map-frame origin; NaN = as datum_latitude_deg [deg]. Default: .nan
    datum_longitude_deg: .nan
    # a dive ends at the first GPS fix after the glider was deeper than this (the post-dive
    # node solves it; the estimator moves its map datum there unless datum_*_deg fix it) [m].
    # Default: 10.0
    end_of_dive_depth_m: 10.0
    # latitude for pressure -> depth before any GPS fix (and without a datum); afterwards the
    # first fix's latitude is used (45 = io.bag's fallback) [deg]. Default: 45.0
    pressure_latitude_deg: 45.0
    # surface pressure subtracted from FluidPressure.fluid_pressure (absolute pressure) to get
    # sea pressure; 101325 = one standard atmosphere, 0 for a driver that publishes sea
    # pressure [Pa]. Default: 101325.0
    pressure_offset_pa: 101325.0
    # inputs are held this long (measurement time) and taken in time order: the tolerated skew
    # between topics (a replay at rate R skews by R x the wall delay) [s]. Default: 10.0
    reorder_window_s: 10.0
    # take every held input once no message has arrived for this long (wall) [s]. Default: 0.5
    idle_flush_s: 0.5
    # frame_id required on adcp/ensemble (ENU axes of the cell velocities); empty = any.
    # Default: "map"
    adcp_frame: "map"
    # frame_id required on attitude; empty = any. Default: "base_link"
    attitude_frame: "base_link"
    # frame_id required on pressure; empty = any. Default: "base_link"
    pressure_frame: "base_link"
    # frame_id required on ttw_velocity (ENU axes); empty = any. Default: "map"
    ttw_frame: "map"
    # frame_id required on gps/fix; empty = any. Default: "gps"
    gps_frame: "gps"
    # period of /diagnostics (wall clock) [s]. Default: 1.0
    diagnostics_period_s: 1.0
    # diagnostics: the rejection rate is taken over the last this many input messages.
    # Default: 200
    rejection_window_messages: 200
    # diagnostics: WARN when more than this fraction of the last rejection_window_messages
    # inputs was rejected. Default: 0.1
    rejection_warn_fraction: 0.1
    # diagnostics: ERROR when, submerged, no ADCP ensemble, TTW or depth sample was taken for
    # this long (measurement time, against the newest input), or no input at all arrived for
    # this long (wall clock) [s]. Default: 300.0
    stale_input_s: 300.0
    # diagnostics: the glider counts as submerged below this depth [m]. Default: 5.0
    submerged_depth_m: 5.0
    # inputs stamped more than this ahead of the node clock are rejected as 'future' (one such
    # stamp would otherwise make every later input 'late'); covers clock offsets and /clock
    # lagging the messages in a fast replay [s]. Default: 600.0
    future_tolerance_s: 600.0
    # frame_id of dive/profiles, dive/path and prior_profile (and required on datum). Default:
    # "map"
    map_frame: "map"
    # which solution's profile becomes the next dive's prior: statespace (combined profile) or
    # inverse2 (mean of descent/ascent). Default: "statespace"
    prior_method: "statespace"
    # bound on the samples buffered for one dive (memory); more are rejected. Default: 500000
    max_samples_per_dive: 500000
    # prior std of the surface layer w in the smoother that makes the hand-over (a second
    # solve per dive with the default window's measurement model and one profile, as navigate
    # does: the estimator's post_dive_surface_layer_std_m_s; dive/* keep the statespace.*
    # model of process); 0 = no w [m/s]. Default: 0.3
    handover_surface_layer_std_m_s: 0.3
    # --- InverseConfig ---
    inverse:
      # ADCP cell velocity error per component [m/s]. Default: 0.02
      adcp_noise_m_s: 0.02
      # GPS fix error per horizontal component; 0 = use each fix's horizontal_std_m [m].
      # Default: 0.0
      gps_error_m: 0.0
      # flight-model TTW velocity error per component after the scale correction [m/s].
      # Default: 0.02
      ttw_noise_m_s: 0.02
      # error of 'glider drifts with the top node' where the flight model does not apply
      # (surface intervals) [m/s]. Default: 0.03
      surface_drift_noise_m_s: 0.03
      # std of the second difference of the ocean velocity per depth bin [m/s]. Default: 0.005
      ocean_smoothness_m_s: 0.005
      # std of the second difference of the glider velocity per nominal time step [m/s].
      # Default: 0.05
      glider_smoothness_m_s: 0.05
      # prior std of the ocean velocity at the deepest glider depth (sets the absolute level
      # only without a post-dive fix) [m/s]. Default: 0.2
      deep_current_prior_m_s: 0.2
      # also use the GPS fixes before the pre-dive fix and after the post-dive fix (surface
      # drift). Default: true
      use_surface_fixes: true
      # surface fixes this long before submerging / after surfacing are used [s]. Default:
      # 1800.0
      surface_fix_window_s: 1800.0
      # depth node spacing of the profile(s) [m]. Default: 5.0
      depth_bin_m: 5.0
      # estimate the complex TTW scale a (speed factor and heading offset of the flight
      # model). Default: true
      fit_ttw_scale: true
      # one-sigma width of the prior a ~ 1 (in speed factor; arg a in rad) [1]. Default: 0.5
      ttw_scale_prior_std: 0.5
      # two profiles: prior std of descent minus ascent at the top of the dive (a random walk
      # up from the bottom; 0 = no such prior) [m/s]. Default: 0.1
      profile_difference_m_s: 0.1
      # the TTW scale a(t) is piecewise linear on nodes at most this far apart (longer than
      # the dive = one constant a) [s]. Default: 1800.0
      ttw_scale_node_spacing_s: 1800.0
      # std of the change of a between neighbouring scale nodes [1]. Default: 0.03
      ttw_scale_drift_std: 0.03
      # estimate the TTW rows' sigma from the dive (variance-component estimation: chi2 of the
      # TTW residuals over their redundancy), starting from ttw_noise_m_s. Default: false
      estimate_ttw_noise: false
      # one constant TTW scale a for the descent and another for the ascent (split at the
      # deepest point) instead of a(t) on time nodes: a flight model whose error depends on
      # the pitch. Default: false
      ttw_scale_per_leg: false
      # two profiles: std of descent minus ascent velocity near the deepest glider depth
      # [m/s]. Default: 0.005
      bottom_match_m_s: 0.005
      # two profiles: depth range above the deepest glider depth where they must agree [m].
      # Default: 20.0
      bottom_match_range_m: 20.0
      # Huber loss on the ADCP rows (IRLS); off = plain least squares as in the paper.
      # Default: true
      robust: true
      # Huber threshold on |residual| / adcp_noise_m_s (2.5 leaves ~95 % of Gaussian cells at
      # full weight) [1]. Default: 2.5
      huber_threshold: 2.5
      # IRLS iteration limit. Default: 10
      robust_max_iterations: 10
      # fewer ensembles with valid cells -> status too_few_ensembles. Default: 10
      min_ensembles: 10
      # multiply variances by the a-posteriori variance factor when it exceeds 1. Default:
      # true
      scale_by_variance_factor: true
      # compute the position std exactly at at most this many evenly spread nodes and
      # interpolate the std linearly between them (0 = every node). Default: 64
      position_std_max_points: 64
    # --- StateSpaceConfig ---
    statespace:
      # one-sigma noise of an ADCP cell velocity, each horizontal component (the inverse's;
      # with the Huber loss 0.025 over-covers the simulator's 95 % profile intervals, 0.994 on
      # realtime_subset, and the CV on the real dives is the same: docs/method.md section 13)
      # [m/s]. Default: 0.02
      adcp_cell_noise_m_s: 0.02
      # one-sigma GPS position error per component; 0 = use each fix's horizontal_std_m [m].
      # Default: 0.0
      gps_position_std_m: 0.0
      # spectral density q of the white acceleration driving the constant-velocity model
      # (velocity variance grows by q per second). Chosen by leave-one-mission-out CV on the
      # shared real dives, which favours stiffer values on every fold (a held-out ensemble's
      # glider velocity is predicted from its neighbours), within what the simulator allows:
      # the glider's velocity jumps by ~0.3 m/s within a minute at the surface and the bottom
      # turn, and 1e-4 smooths those jumps (profile RMSE on paper_like 0.026 at 1e-2, 0.028 at
      # 1e-3, 0.033 at 1e-4; docs/method.md section 13) [m^2/s^3]. Default: 0.001
      acceleration_psd_m2_s3: 0.001
      # one-sigma error of the scaled flight-model TTW velocity, per component [m/s]. Default:
      # 0.04
      ttw_model_error_m_s: 0.04
      # one-sigma error of 'at the surface the glider drifts with the current at its depth'
      # (windage, Stokes drift), applied at every time node while the glider is at the surface
      # [m/s]. Default: 0.05
      surface_drift_noise_m_s: 0.05
      # at filling nodes under water (no TTW sample: a flight-model gap) the glider moves
      # through the water by 0 +- this (a glider's horizontal speed), so a long gap cannot let
      # the velocity wander off [m/s]. Default: 0.3
      ttw_gap_std_m_s: 0.3
      # one-sigma change of the current between adjacent depth bins [m/s per bin]. Default:
      # 0.02
      profile_difference_m_s: 0.02
      # weak prior on every profile bin (0 +- this) when no prior profile is given [m/s].
      # Default: 1.0
      profile_prior_std_m_s: 1.0
      # spacing of the profile's depth nodes [m]. Default: 5.0
      depth_bin_m: 5.0
      # deepest profile node; 0 = from the data (deepest cell or glider depth) [m]. Default:
      # 0.0
      max_depth_m: 0.0
      # longest interval between time nodes: longer gaps get filling nodes [s]. Default: 20.0
      time_step_s: 20.0
      # prior width of the complex TTW scale a around 1 (each of Re a, Im a). Default: 0.5
      ttw_scale_prior_std: 0.5
      # one complex TTW scale for the descent and another for the ascent (split at the deepest
      # point): a flight model whose error depends on the pitch (batch only; the sliding
      # window keeps one scale). Default: false
      ttw_scale_per_leg: false
      # a profile for the descent and another for the ascent (split at the deepest point),
      # tied like the two-profile inverse's: equal within leg_bottom_match_range_m of the
      # bottom, their difference a random walk up from there reaching leg_difference_m_s at
      # the top (batch only). Chosen by leave-one-mission-out CV on the shared real dives
      # (every fold chooses it) and by the per-leg profile RMSE on the simulator:
      # docs/method.md section 13. Default: true
      descent_ascent_profiles: true
      # two profiles: prior std of descent minus ascent at the top of the dive (the
      # two-profile inverse's profile_difference_m_s) [m/s]. Default: 0.1
      leg_difference_m_s: 0.1
      # two profiles: std of descent minus ascent near the deepest glider depth [m/s].
      # Default: 0.005
      leg_bottom_match_m_s: 0.005
      # two profiles: depth range above the deepest glider depth where they agree [m].
      # Default: 20.0
      leg_bottom_match_range_m: 20.0
      # prior on the first node's position (0 +- this): a placeholder that only matters when
      # no GPS fix anchors the track [m]. Default: 10000.0
      initial_position_std_m: 10000.0
      # prior on the first node's over-ground velocity (0 +- this) [m/s]. Default: 2.0
      initial_velocity_std_m_s: 2.0
      # Huber loss on the ADCP rows by iteratively reweighted least squares, as the inverse
      # (chosen by leave-one-mission-out CV; docs/method.md section 13). Batch only: the
      # sliding window stays plain least squares, so it equals the batch with robust off.
      # Default: true
      robust: true
      # Huber threshold on |whitened ADCP residual| (east + i north): beyond it a cell's
      # weight falls as threshold / |r|. Default: 2.5
      huber_threshold: 2.5
      # IRLS iteration limit (solves per dive). Default: 10
      robust_max_iterations: 10
      # growth of a prior profile's uncertainty with its age (a depth-coherent random walk):
      # variance += this^2 per hour [m/s/sqrt(h)]. Default: 0.03
      prior_drift_m_s_per_sqrt_h: 0.03
      # stationary std of the depth-uniform current anomaly b(t) (per component): the time
      # variation of the current during a dive that a single profile u_o(z) cannot hold
      # (internal tides, inertial motions: 5-10 cm/s). 0 = off (a current constant in time,
      # the paper's model). Calibrated on the simulator: bench/bench_sliding_window.py
      # --calibration [m/s]. Default: 0.02
      current_anomaly_std_m_s: 0.02
      # correlation time tau of b(t) (first-order Gauss-Markov: b_{k+1} = exp(-dt/tau) b_k +
      # w) [s]. Default: 3600.0
      current_anomaly_time_s: 3600.0
      # compute the position std exactly at at most this many evenly spread nodes (refined
      # around the GPS fixes) and interpolate it linearly between them (0 = every node).
      # Default: 64
      position_std_max_points: 64
      # prior std of the surface-layer velocity w (per component): the glider at the surface
      # drifts with u_o(0) + w (windage, Stokes drift, a surface layer the deeper water does
      # not share); 0 = no such unknown (the drift is u_o(0)) [m/s]. Default: 0.0
      surface_layer_std_m_s: 0.0
      # added to a prior profile's age: it must hold over the coming dive, whose middle is ~1
      # h after its start for a 2-4 h dive [s]. Default: 3600.0
      prior_lead_s: 3600.0
    # --- InputCheckConfig ---
    checks:
      # TTW samples faster than this are rejected as implausible [m/s]. Default: 2.0
      max_ttw_speed_m_s: 2.0
      # depth samples implying a faster vertical speed are rejected [m/s]. Default: 2.0
      max_vertical_speed_m_s: 2.0
      # GPS fixes implying a faster drift from the previous fix (beyond 3 sigma of both fixes)
      # are rejected [m/s]. Default: 5.0
      max_gps_speed_m_s: 5.0
      # fixes farther than this from a datum set by parameter are rejected (a wrong datum, or
      # a fix from elsewhere); the local tangent plane is only accurate to ~1e-4 relative
      # within a few hundred km [m]. Default: 200000.0
      max_datum_distance_m: 200000.0
      # a prior profile whose depth-mean current differs from the recent post-dive history
      # (the last accepted priors, else the window's own estimate) by more than this, beyond 3
      # sigma of both, is rejected [m/s]. Default: 0.25
      max_prior_disagreement_m_s: 0.25
      # a prior profile must be stamped within this of a GPS fix the estimator accepted (the
      # post-dive node stamps it with the surfacing fix) [s]. Default: 5.0
      prior_time_tolerance_s: 5.0
      # a hand-over whose TTW scale |a| is outside [1/this, this] (a flight model this many
      # times off in speed; real Seaglider dives reach ~1.6) is rejected with its profile.
      # Default: 3.0
      max_handover_ttw_scale_ratio: 3.0
      # a hand-over whose TTW scale turns the flight model's direction by more than this (|arg
      # a|) is rejected with its profile [deg]. Default: 45.0
      max_handover_ttw_heading_deg: 45.0
      # a hand-over whose surface-layer velocity w (surface drift minus the submerged current)
      # is faster than this is rejected with its profile [m/s]. Default: 1.0
      max_handover_surface_layer_m_s: 1.0
      # the first fix after a dive is rejected when it is farther from the dead-reckoned
      # prediction (TTW + the previous dive's DAC) than this x the dive's duration + 3 sigma
      # of both fixes: the change of the dive-averaged current from one dive to the next
      # (cross-validated over the missions: docs/reliability.md) [m/s]. Default: 0.21
      surfacing_current_change_m_s: 0.21
      # the same bound without a previous dive's DAC (the first dive, or after a dive more
      # than 10 % without TTW samples): a current a glider cannot make way against [m/s].
      # Default: 1.5
      max_depth_mean_current_m_s: 1.5
