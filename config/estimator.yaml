# estimator_node parameters (sliding-window estimator)
#
# Generated from the config dataclasses (the only copy of each default) by
#   python -m glider_adcp_nav.nodes.params
# Every value below is the default; edit a copy for a vehicle. Use with
#   ros2 run glider_adcp_nav <node> --ros-args --params-file <this file>
/**/estimator:
  ros__parameters:
    # --- EstimatorNodeConfig ---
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
    # frame_id of the local ENU frame (odometry, profiles, markers, datum; also required on
    # prior_profile). Default: "map"
    map_frame: "map"
    # child_frame_id of odometry (glider body). Default: "base_link"
    base_frame: "base_link"
    # frame_id of the estimated position on fix. Default: "base_link"
    fix_frame: "base_link"
    # depth one-sigma used in odometry/fix when the pressure input states no variance [m].
    # Default: 0.5
    default_depth_std_m: 0.5
    # attitude one-sigma per axis used in odometry when the attitude input states no
    # covariance [rad]. Default: 0.035
    default_attitude_std_rad: 0.035
    # minimum measurement time between output updates (0 = after every ADCP ensemble and GPS
    # fix) [s]. Default: 0.0
    publish_period_s: 0.0
    # minimum measurement time between publications of the window profile (current_profile,
    # its table, the markers), which a pilot reads over minutes; odometry and fix follow every
    # update, and a GPS fix publishes the profile too (0 = with every update) [s]. Default:
    # 60.0
    profile_period_s: 60.0
    # file the window state is saved to (atomically) and resumed from after a restart; empty =
    # no checkpoints. Default: ""
    checkpoint_path: ""
    # save the checkpoint this often (wall clock) if samples were taken since the last save: a
    # kill loses at most this much input [s]. Default: 30.0
    checkpoint_period_s: 30.0
    # resume from the checkpoint only if the first input after the start is at most this much
    # later (measurement time) than its newest state: the same dive; otherwise start cold [s].
    # Default: 900.0
    checkpoint_resume_gap_s: 900.0
    # prior_profile and prior_handover (the post-dive node publishes them together) wait this
    # long (wall) for each other; then a profile is applied alone (the window keeps its own
    # TTW scale and surface layer) and lone scalars are dropped, both counted [s]. Default:
    # 2.0
    handover_wait_s: 2.0
    # --- SlidingWindowConfig ---
    estimator:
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
      # one-sigma noise of an ADCP cell velocity, each horizontal component (calibrated on the
      # simulator: bench/bench_sliding_window.py --calibration) [m/s]. Default: 0.025
      adcp_cell_noise_m_s: 0.025
      # one-sigma GPS position error per component; 0 = use each fix's horizontal_std_m [m].
      # Default: 0.0
      gps_position_std_m: 0.0
      # spectral density q of the white acceleration of the constant-velocity model
      # (StateSpaceConfig): loose, so that the window follows the velocity jumps at the
      # surface and the bottom turn as they arrive [m^2/s^3]. Default: 0.01
      acceleration_psd_m2_s3: 0.01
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
      # prior on every profile bin (0 +- this) when no prior profile is given; with the first
      # differences it is a current of ~0.08 m/s std correlated over ~150 m, which keeps the
      # first dive's level from following the surface drift alone [m/s]. Default: 0.3
      profile_prior_std_m_s: 0.3
      # spacing of the profile's depth nodes [m]. Default: 5.0
      depth_bin_m: 5.0
      # deepest profile node of the window (a fixed, bounded depth grid; cells below it are
      # dropped) [m]. Default: 1000.0
      max_depth_m: 1000.0
      # longest interval between time nodes: longer gaps get filling nodes [s]. Default: 20.0
      time_step_s: 20.0
      # prior width of the complex TTW scale a around 1 (each of Re a, Im a). Default: 0.5
      ttw_scale_prior_std: 0.5
      # one complex TTW scale for the descent and another for the ascent (split at the deepest
      # point): a flight model whose error depends on the pitch (batch only; the sliding
      # window keeps one scale). Default: false
      ttw_scale_per_leg: false
      # one profile (the ascent is not known before the window reaches it). Default: false
      descent_ascent_profiles: false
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
      # plain least squares (the Huber loss is batch only). Default: false
      robust: false
      # Huber threshold on |whitened ADCP residual| (east + i north): beyond it a cell's
      # weight falls as threshold / |r|. Default: 2.5
      huber_threshold: 2.5
      # IRLS iteration limit (solves per dive). Default: 10
      robust_max_iterations: 10
      # growth of a prior profile's (the previous dive's) uncertainty with its age,
      # depth-coherent: variance += this^2 per hour. Onboard the previous dive's GPS-anchored
      # profile is a better guide to the level under water than the surface drift, so it is
      # trusted more than in the batch [m/s/sqrt(h)]. Default: 0.01
      prior_drift_m_s_per_sqrt_h: 0.01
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
      # prior std of the surface-layer velocity w (per component) until a post-dive hand-over
      # measured it: at the surface the glider drifts with u_o(0) + w. Tight on the first dive
      # (nothing is known of w yet, and the drift is then the best guide to the level); later
      # dives start w from the hand-over, so the drift informs w and the surface track rather
      # than the level under water. 0 = no w (docs/method.md §6) [m/s]. Default: 0.02
      surface_layer_std_m_s: 0.02
      # added to a prior profile's age: it must hold over the coming dive, whose middle is ~1
      # h after its start for a 2-4 h dive [s]. Default: 3600.0
      prior_lead_s: 3600.0
      # prior std of w in the post-dive smoother that makes the hand-over: with GPS at both
      # ends of the dive it measures w from the drift against the GPS-anchored profile [m/s].
      # Default: 0.3
      post_dive_surface_layer_std_m_s: 0.3
      # longest time span of the states kept in the window (older ones are marginalised) [s].
      # Default: 300.0
      window_s: 300.0
      # most time nodes kept in the window (bounds memory and work: the information matrix
      # holds (J + 2 + ns (this + 1))^2 complex numbers: J depth nodes, a, the surface layer
      # w, ns = 2 or 3 unknowns per node). Default: 64
      max_window_states: 64
      # a gap between samples longer than this (longer than any dive) restarts the state, the
      # profile kept as a prior, instead of filling it with nodes: it bounds the filling nodes
      # of one gap to max_gap_s / time_step_s [s]. Default: 43200.0
      max_gap_s: 43200.0
      # dive-to-dive change of the TTW scale a (each of Re a, Im a): added in quadrature to
      # the std of a scale handed over by the post-dive solution. Default: 0.05
      ttw_scale_change_std: 0.05
      # dive-to-dive change of the surface-layer velocity w (per component): added in
      # quadrature to the std of a w handed over by the post-dive solution [m/s]. Default: 0.1
      surface_layer_change_m_s: 0.1
      # rate of the random walk of the current's level from one dive to the next that the
      # reported uncertainty assumes until the mission's own post-dive profiles show a change
      # (then their mean observed rate); only the part beyond prior_drift is added, to the
      # reported covariance, never to the estimate: no row under water measures the level.
      # Chosen by leave-one-mission-out cross validation of the surfacing log score; 0 = off
      # (docs/method.md §6, "Reported uncertainty") [m/s/sqrt(h)]. Default: 0.05
      level_change_prior_m_s_per_sqrt_h: 0.05
      # change model of the current's level from one dive to the next, applied to the
      # post-dive profile handed over (forecast.MODELS: persistence, smoothing, trend, tidal
      # -- the profile as solved until the hand-overs span tidal_min_span_h, 24 h; none = the
      # profile as solved with the prior_drift age inflation). Chosen by leave-one-mission-out
      # cross validation on 14-dive missions (docs/method.md §6, "Forecast"). Default: "tidal"
      forecast_model: "tidal"
      # share of the last dive-to-dive slope of the level the trend forecast carries forward
      # (0 = persistence, 1 = straight-line extrapolation). Default: 0.5
      forecast_trend_damping: 0.5
      # weight of the newest post-dive level in the smoothing forecast. Default: 0.5
      forecast_smoothing: 0.5
      # how many observed dive-to-dive forecast errors the prior_drift variance counts as in
      # the forecast's learned level variance. Default: 2.0
      forecast_prior_weight: 2.0
