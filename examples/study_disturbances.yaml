# The disturbance study of docs/CONTROL.md ("The study"): both laws on the x500 over the
# cases below, 20 seeds each, paired by seed. Regenerate the committed report with
#   python -m fc.lab.study examples/study_disturbances.yaml --out docs/study
# Fields: fc/lab/study.py; the disturbance schedules: sim/disturbances.py.
airframe: x500            # the thesis airframe has no drag (wind would not act on it)
controllers: [quat, lqr]
seeds: 20
trajectories:
  # the thesis' spiral (eq. 3.1) with a 10 s climb instead of 40 s, its first 60 s
  spiral: {name: spiral, kw: {climb_s: 10}, duration_s: 70, window_s: [25, 60]}
  # the 20 m mission square at 5 m/s, 10 m up (reference arrival 21.3 s)
  square: {name: square, duration_s: 25, window_s: [3, 18]}
cases:
  still_air: {}
  wind_5:                 # steady 5 m/s from a random direction, no height profile
    disturbances: {params: {SIM_WIND_SPD: 5, SIM_WIND_T: 1}}
    random: {params.SIM_WIND_DIR: [0, 360]}
  wind_10:
    disturbances: {params: {SIM_WIND_SPD: 10, SIM_WIND_T: 1}}
    random: {params.SIM_WIND_DIR: [0, 360]}
  turbulence:             # MIL-F-8785C moderate (W20 = 30 kt) on a 5 m/s mean wind
    disturbances: {params: {SIM_WIND_SPD: 5, SIM_WIND_T: 1, SIM_WIND_TURB: 15.4}}
    random: {params.SIM_WIND_DIR: [0, 360]}
  gust:                   # 1-cos, 10 m/s peak, 2 s long, random direction and time
    disturbances:
      gusts: [{t_s: 0, duration_s: 2.0, amplitude_ned_m_s: [0, 0, 0]}]
    random: {gusts.0.t_s: window, gusts.0.amplitude_ned_m_s: {direction_xy: 10.0}}
  torque_impulse:         # 0.3 N m for 0.1 s about a random horizontal axis
    disturbances:
      impulses: [{t_s: 0, duration_s: 0.1, torque_frd_nm: [0, 0, 0]}]
    random: {impulses.0.t_s: window, impulses.0.torque_frd_nm: {direction_xy: 0.3}}
  payload_20:             # +20 % mass (0.4 kg) picked up at a random time
    disturbances: {payload: [{t_s: 0, mass_kg: 0.4}]}
    random: {payload.0.t_s: window}
  inertia_plus_30:        # the controller believes the inertia 30 % higher
    disturbances: {model_error: {inertia: 1.3}}
  inertia_minus_30:
    disturbances: {model_error: {inertia: 0.7}}
  ekf:                    # sensor noise + the EKF (docs/SENSORS.md), seeded per flight;
    params: {FC_EST_TYPE: 1}  # the flight boots the estimator first (fc.lab.flight)
