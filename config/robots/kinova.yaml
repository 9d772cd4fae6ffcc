# Kinova Jaco j2s6s200 of example-robot-data (its URDF as installed: joints 1, 4 and 6 are
# continuous), a camera on the end effector; the fingers are fixed joints in this URDF.
urdf: package://example-robot-data/robots/kinova_description/robots/kinova.urdf
# joints: default, the 6 on the chain base -> j2s6s200_end_effector
camera_link: j2s6s200_end_effector
# optical frame 3 cm off the approach axis (end effector -z) and 2 cm in front of it, looking
# along the approach axis (end effector +x), image x along end effector +y
hand_eye: [0, 0, 1, 0.02,  1, 0, 0, 0,  0, 1, 0, -0.03,  0, 0, 0, 1]
# base turned a quarter turn, shoulder near vertical, elbow and wrist bent forward: the camera
# 0.3 m above the base, 0.5 m in front of it, looking 20 deg down along +x, image upright
q0: [1.53, 2.83, 5.66, -0.05, 4.05, 0.02]
# target_center: default, 0.45 m along the optical axis at q0 (0.15 m above the base plane)
