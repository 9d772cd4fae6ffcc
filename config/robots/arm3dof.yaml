# The paper's 3-DOF arm (config/arm3dof.urdf) with its camera at the tip of link 3.
urdf: ../arm3dof.urdf
joints: [joint1, joint2, joint3]
camera_link: camera_optical_frame   # the URDF's own optical frame, so hand_eye is identity
q0: [0.05, 0.0, 0.0]
target_center: [0.72, 0.0, 0.15]    # 0.45 m in front of the camera at q = 0
target_plane: [0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
