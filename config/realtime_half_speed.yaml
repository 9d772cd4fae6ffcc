# vtrack demo --realtime --config config/realtime_half_speed.yaml: for a machine that cannot run
# the loop at 1x real time (the same as --real-time-factor 0.5): the bridge paces sim time at
# half the wall clock, so every node has twice the CPU time per control period.
sim_bridge:
  ros__parameters:
    real_time_factor: 0.5
