# A quick sweep: 8 short runs (2 controllers x 2 position-loop rates x 2 wind draws), under
# a minute on 2 cores. Run it with
#     python -m fc sweep examples/quick_sweep.yaml --out runs/quick
# and read runs/quick/report.md; docs/LAB.md explains every field.
name: quick
base:
  airframe: x500
  trajectory: step          # hover at 3 m, then a 1 m step north at t = 1 s
  duration_s: 3.0
grid:
  controller: [quat, lqr]
  rates.FC_POS_RATE: [50, 100]
random:
  n: 2
  seed: 7
  inputs:
    disturbances.params.SIM_WIND_SPD: {uniform: [0.0, 4.0]}   # steady wind [m/s]
seeds: [0]
