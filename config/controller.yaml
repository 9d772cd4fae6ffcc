# Tuned default of the controller node for the simulated 3-DOF arm (config/arm3dof.urdf),
# with the bridge's camera (the paper's intrinsics, 640x400, 100 fps) and 100 Hz control.
# `vtrack simulate` reads the same file, so the ROS-free runs use exactly these gains.
# Units: lam [1/s]; K1 [N m s/rad]; K2 on D̂ᵀ ẑ s_y; K3 [N m]; K4 [1/s]; see README.
controller:
  ros__parameters:
    controller_type: paper
    rate_hz: 100.0
    joints: [joint1, joint2, joint3]
    camera_frame: camera_optical_frame
    lam: 20.0
    K1: 0.5
    K2: 5.0e-8
    K3: 0.0
    boundary: 0.05
    K4: 5.0
    adapt_gain: 500.0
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
    hold_stiffness: 10.0              # N m/rad: and a pull back to where hold began (after a
                                      # violent target loss the adapted φ̂ may be off in gravity)
    publish_ros2_control: false       # also Float64MultiArray on /effort_controller/commands
    sync_inputs: false                # true: step on each joint state (the bridge's lockstep)
    sync_wait: 0.05                   # wall s to wait for the feature of a joint state's stamp
    diagnostics_period: 1.0           # s
