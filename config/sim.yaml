# PyBullet bridge (sim_bridge): the paper's arm and eye-in-hand camera, simulated.
#   ros2 run vtrack_ros sim_bridge --ros-args --params-file config/sim.yaml
# Every parameter is declared with a description and range (see sim_bridge/node.py).
sim_bridge:
  ros__parameters:
    urdf: ""                          # path, file:// or package:// URI; empty: config/arm3dof.urdf
    joints: [joint1, joint2, joint3]  # controlled; []: every movable joint; others locked
    camera_link: ""                   # the link the camera is on, at hand_eye; "": camera_frame
    camera_frame: camera_optical_frame
    hand_eye: []                      # optical frame in the camera link, 16 row-major; []: identity
    initial_positions: [0.05, 0.0, 0.0]   # rad, of the joints (or of every movable joint)
    physics_rate: 1000.0              # Hz; control_period must be a whole number of steps
    control_period: 0.01              # s, joint states and effort commands
    camera_rate: 100.0                # frames/s; 1/camera_rate a whole number of periods
    time_mode: lockstep               # lockstep (sim time, /clock) or realtime (wall clock)
    real_time_factor: 1.0             # realtime: sim s per wall s paced to (< 1: a slow machine)
    lockstep_timeout: 1.0             # wall s to wait for the command of a period, then the action below
    startup_timeout: 30.0             # wall s to wait for a controller before t = 0 (0: none)
    command_timeout_action: hold      # once commands stop: hold the position (a driver's safety
    #                                   stop) or zero torque (the arm falls)
    command_timeout: 0.5              # realtime / paused: that action once the command is older;
    #                                   longer than the controller's joint_state_timeout + a period,
    #                                   else the arm falls between its last command and the hold;
    #                                   and than a 0.3 s controller stall (test_stalls), which a
    #                                   shorter timeout turns into a fall
    duration: 0.0                     # sim s after which the node exits 0 (0: until stopped)
    paused: false                     # true withholds /joint_states (fault tests; runtime)
    trajectory:
      kind: circle                    # static, circle, figure8, random, steps, csv
      csv: ""                         # for kind csv: path, absolute or under config/
      center: [0.72, 0.0, 0.15]       # m, base frame: 0.45 m in front of the camera at q = 0
      amplitude: 0.04                 # m
      frequency: 0.3                  # Hz
      plane: [0.0, 1.0, 0.0, 0.0, 0.0, 1.0]   # the two axes of the motion plane
      step_period: 4.0                # s, kind steps
      seed: 0                         # kind random
      relative: false                 # csv: offsets from center
    target:
      radius: 0.01                    # m
      rgb: [220.0, 30.0, 30.0]
    camera:                           # the paper's calibration
      fx: 2182.0
      fy: 2186.0
      cx: 340.0
      cy: 199.0
      width: 640
      height: 400
    renderer: fast                    # fast (analytic sphere on a fixed background) or tiny
    image:
      noise_sigma: 0.0                # grey levels
      motion_blur: false
      exposure: 0.004                 # s, with motion blur (5 views over it)
      drop_probability: 0.0
      latency_frames: 0
      seed: 0
      encoding: rgb8                  # or bayer_rggb8 (a raw camera's mosaic, a third of the bytes)
