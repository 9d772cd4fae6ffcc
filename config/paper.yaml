# The values of Wang, Liu & Chen (2010), Sec. IV, as controller-node parameters.
#   ros2 run vtrack_ros controller --ros-args --params-file config/paper.yaml
# For the record and for comparison: on our simulated arm these gains do NOT work as they
# stand (the tuned ones are config/controller.yaml). What cannot be used as-is, and why:
#
# - K2 = 0.0008 is in the paper's (unstated) units; with pixel units the image term
#   D̂ᵀ K2 ẑ s_y acts as a joint gain K2·|D̂|² on s_q (ẑ s_y = D̂ s_q), and |D̂| ≈ 1.6e3-2.0e3
#   px·m/rad on config/arm3dof.urdf at the start pose, so K2·|D̂|² ≈ 2000-3200 N m s/rad against
#   H ≈ 0.011-0.022 kg m² per joint: at 17 ms sampling gain·dt/H ≈ 1500-5000 (stable needs « 1),
#   and 1 px/s of s_y already asks for ≈ 0.6 N m, so any error beyond a fraction of a pixel
#   saturates the 1-2 N m limits. Ours: K2 = 5e-8 (config/controller.yaml).
#   So `vtrack simulate --config config/paper.yaml` (17 ms, 4 cm circle or static target)
#   diverges with the torques at the 2 N m limit, where config/controller.yaml tracks.
# - K5 = 0.2 is a scalar: K5⁻¹ = 5 on every parameter. Our adaptation gain is
#   K5⁻¹ = adapt_gain · diag(scale_i²) / h̄, scale_i = max(|φ̂(0)_i|, floor), because masses
#   (0.1 kg) and inertias (1e-5 kg m²) differ by four orders, and h̄ the mean joint inertia at
#   the start pose (0.0167 kg m² on config/arm3dof.urdf); adapt_gain = 5 · h̄ = 0.084 below is
#   the paper's number in our form, i.e. K5⁻¹_i = 5·scale_i² (slow). The literal uniform
#   K5⁻¹ = 5 on our 36 parameters diverges in ROS-free simulation (design notes).
# - φ̂(0): the paper lists a hand-derived 17-parameter vector for its own regressor,
#     (0.0022 0 0.0032 0 0.0005 0.0009 -0.0027 0.0005 0.0005 0.0035 0.0005 0.0012 -0.0001
#      0.002 0.0004 0.0259 0.0061)ᵀ,
#   whose layout is not given; ours is 10 per body (m, m·c, inertia about the body origin),
#   then armature and viscous friction per joint (36 for 3 joints), so phi0 is left empty
#   (the URDF's values; phi0_scale scales them).
# - λ is not given in the paper: 20 /s as in our tuning.
# - the paper's sgn(s_q): boundary 0; no projection of φ̂: phi_bound 0; pseudo-inverse of D̂:
#   pinv_damping must be > 0, and 1 px·m/rad is negligible next to |D̂| ≈ 1e3.
# - 17 ms sampling: rate_hz 58.8 (timer mode). In the bridge's lockstep (sync_inputs) the
#   period is the bridge's control_period (config/sim.yaml: 10 ms) whatever rate_hz says.
# - intrinsics α = 2182, γ = 2186, u0 = 340, v0 = 199 px (override camera_info); 100 fps.
controller:
  ros__parameters:
    controller_type: paper
    rate_hz: 58.8235294117647         # 1 / 17 ms
    joints: [joint1, joint2, joint3]
    camera_frame: camera_optical_frame
    intrinsics: [2182.0, 2186.0, 340.0, 199.0]   # alpha, gamma, u0, v0 [px]
    lam: 20.0                         # not in the paper
    K1: 0.3
    K2: 0.0008                        # saturates: see above
    K3: 0.5
    boundary: 0.0                     # the paper's sgn
    K4: 0.5
    adapt_gain: 0.084                 # (1 / K5) · h̄, K5 = 0.2; per-parameter scaled, see above
    accel_weight: 1.0
    pinv_damping: 1.0
    phi_bound: 0.0                    # the paper has no projection
    nominal_depth: 0.45               # not in the paper: initial x̂ on the first ray
# `vtrack simulate --config config/paper.yaml` samples like the paper (the node ignores this)
simulate:
  ros__parameters:
    control_period: 0.017
