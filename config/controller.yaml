# Default of the controller node for any arm (tested on config/arm3dof.urdf, the UR5 and the
# Panda of example-robot-data, and an arm the tests make), any camera and 100 Hz control.
# `vtrack simulate` reads the same file, so the ROS-free runs use exactly these gains.
# K1 and K2 are not given: they are derived at the start pose from the model, K1 =
# bandwidth · H(q0), K2 = image_bandwidth · (D̂ H⁻¹ D̂ᵀ)⁻¹ (rates in rad/s, so they carry
# across arms and cameras; the node logs them). Give K1 [N m s/rad] per joint and K2 per
# image axis to override. Units: lam [1/s]; K3 [N m]; K4 [1/s]; see README.
# `prediction` (s): the command is computed for the state it will act on, from the commands in
# flight: set it to the time from a joint state's sample to its torque acting (the actuation
# delay). 0 here, since in lockstep (the demo's default) a command acts at its own sample;
# `vtrack demo --realtime` sets 0.0075 s, and `vtrack simulate --actuation-delay S` sets S
# (plus half the --timer-jitter) unless --prediction is given. Any prediction > 0 without a
# delay to compensate makes the steps trajectory chatter at the torque limit
# (test_closed_loop), and 0.01 s with noise drifted φ̂ over 60 s; without prediction 20 ms of
# delay diverges. Measured figures: docs/results.md, sections "Timing" and "Departures from the
# paper".
controller:
  ros__parameters:
    controller_type: paper
    rate_hz: 100.0
    joints: [joint1, joint2, joint3]
    camera_frame: camera_optical_frame
    lam: 20.0
    bandwidth: 30.0                   # rad/s: K1 = bandwidth · H(q0) (K1 not given)
    image_bandwidth: 5.0              # rad/s: K2 = image_bandwidth · (D̂ H⁻¹ D̂ᵀ)⁻¹ (K2 not given)
    inertia_floor: 0.001              # kg m²: least joint inertia for the model gains
    null_gain: 2.0                    # 1/s: posture (q0) in the null space of the image task
    limit_gain: 5.0                   # 1/s: speed toward a joint limit ≤ limit_gain · distance
    limit_margin: 0.02                # rad: closest approach; reported (WARN) within 2x this
    K3: 0.0
    boundary: 0.05
    K4: 5.0
    prediction: 0.0                   # s: your actuation delay (see above)
    adapt_gain: 4.0                   # K5⁻¹ = adapt_gain · diag(scale²) / inertia acted on
    accel_weight: 1.0
    pinv_damping: 1.0
    phi_bound: 10.0
    nominal_depth: 0.45
    rate_estimator: ego_motion
    rate_window: 0.1
    rate_degree: 2
    max_image_accel: 5000.0
    ibvs_kv: 30.0                     # kinematic_ibvs baseline only
    # --- node only (vtrack simulate ignores these) ---
    feature_timeout: 0.2              # s: hold when the newest feature is older (target lost)
    joint_state_timeout: 0.1          # s: hold when the newest joint state is older
    stamp_tolerance: 0.05             # s: a feature stamp may be this far ahead of the clock
    fault_retry: 1.0                  # s in fault (non-finite core result) before retrying; 0: stay
    hold_damping: 0.2                 # N m s/rad: hold = gravity compensation - damping * qd
    hold_stiffness: 0.0               # N m/rad: optional pull back to where hold began (the
                                      # hold's physical φ̂ keeps the arm up without it: test_hold)
    publish_ros2_control: false       # also Float64MultiArray on /effort_controller/commands
    sync_inputs: false                # true: step on each joint state (the bridge's lockstep)
    sync_wait: 0.05                   # wall s to wait for the feature of a joint state's stamp
    diagnostics_period: 1.0           # s
