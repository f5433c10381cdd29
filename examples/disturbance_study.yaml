# The disturbance study as a sweep: the thesis spiral (440 s) and the 20 m square, each in
# still air, steady wind 5 and 10 m/s, moderate turbulence, a 1-cos gust, a torque impulse,
# +20 % payload and +-30 % inertia mismatch, 20 seeds per controller:
#     2 trajectories x 9 cases x 2 controllers x 20 seeds = 720 runs
# Long: about 2 h on 2 cores (each spiral flight is ~5-8 s of CPU); on a cluster,
#     ray start --head                      # on one machine; note its HOST:6379
#     ray start --address HOST:6379         # on the others
#     python -m fc sweep examples/disturbance_study.yaml --out runs/study --address HOST:6379
# Interrupted, the same command resumes. Fields: docs/LAB.md.
name: disturbance_study
base:
  airframe: x500
grid:
  trajectory: [spiral, square]
  controller: [quat, lqr]
  disturbances:
    - {}                                                        # still air
    - {params: {SIM_WIND_SPD: 5.0, SIM_WIND_DIR: 90.0}}         # steady wind 5 m/s from east
    - {params: {SIM_WIND_SPD: 10.0, SIM_WIND_DIR: 90.0}}        # steady wind 10 m/s
    - {params: {SIM_WIND_SPD: 5.0, SIM_WIND_TURB: 1.5}}         # moderate turbulence
    - {gusts: [{t_s: 15.0, duration_s: 2.0, amplitude_ned_m_s: [0.0, 6.0, 0.0]}]}
    - {impulses: [{t_s: 15.0, duration_s: 0.05, torque_frd_nm: [1.0, 0.0, 0.0]}]}
    - {payload: [{t_s: 10.0, mass_kg: 0.4}]}                    # +20 % of the x500's 2 kg
    - {model_error: {inertia: 1.3}}
    - {model_error: {inertia: 0.7}}
seeds: {count: 20, start: 0}
