# The paper's controller as printed (Wang, Liu & Chen 2010, eqs. 16-33) where the package
# departs from it, everything else as config/controller.yaml, so the effect of the
# departures can be measured side by side:
#   vtrack simulate --config config/paper_as_printed.yaml [--param-scale 0.5]
#   ros2 run vtrack_ros controller --ros-args --params-file config/paper_as_printed.yaml
# The three departures:
# - rate_estimator polyfit: ẏ (and ÿ) differentiated from the feature stream alone, as the
#   paper measures ẏ; the default ego_motion takes the camera's part of ẏ from q̇ (Ĵ q̇).
#   Window 0.05 s: of 0.03 / 0.05 / 0.1 s only 0.05 s does not diverge (3-DOF arm, circle).
# - K3 sgn(s_q) with boundary 0 (the paper's sgn, no boundary layer). The paper asks K3 to
#   exceed the bound of what the estimated accelerations leave out of q̈_r; of 0.005, 0.02
#   and 0.05 N m, 0.02 tracks best (a larger K3 chatters at 100 Hz, a smaller one does not
#   cover the residual).
# - pinv_damping 1e-6 px m/rad: D̂⁺ = D̂ᵀ(D̂D̂ᵀ)⁻¹ where D̂ has rank 2 (|D̂| ≈ 1e3).
# Measured against config/controller.yaml, alone and together with the other departures, by
# bench/departures.py: docs/results.md section "Departures from the paper" and
# the README's table.
controller:
  ros__parameters:
    controller_type: paper
    rate_hz: 100.0
    joints: [joint1, joint2, joint3]
    camera_frame: camera_optical_frame
    lam: 20.0
    bandwidth: 30.0
    image_bandwidth: 5.0
    inertia_floor: 0.001
    null_gain: 2.0
    limit_gain: 5.0
    limit_margin: 0.02
    K3: 0.02                          # N m, the paper's sgn term (see above)
    boundary: 0.0                     # sgn, as printed
    K4: 5.0
    adapt_gain: 4.0
    accel_weight: 1.0
    pinv_damping: 1.0e-6              # as printed: no damping where D̂ is invertible
    phi_bound: 10.0
    nominal_depth: 0.45
    rate_estimator: polyfit           # as printed: ẏ from the features
    rate_window: 0.05
    rate_degree: 2
    max_image_accel: 5000.0
    # as printed, φ has no dry friction: its Coulomb parameters stay at φ̂(0) = 0 (with the
    # default 0.05 this file's pure sgn K3 term and the adapting dry friction diverge on the
    # circle: bench/departures.py)
    coulomb_scale: 0.0
