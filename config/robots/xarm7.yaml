# UFACTORY xArm7 of example-robot-data (its URDF as installed), a camera on the flange.
urdf: package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf
# joints: default, the 7 on the chain link_base -> link_eef
camera_link: link_eef
# optical frame 3 cm off the flange axis (link_eef +x) and 2 cm in front of it, looking along
# link_eef +z, image x along link_eef +y (so the image is upright with joint 7 at 0)
hand_eye: [0, -1, 0, 0.03,  1, 0, 0, 0,  0, 0, 1, 0.02,  0, 0, 0, 1]
# arm in its vertical plane (joints 1, 3, 5, 7 at 0), the wrist pitched forward: the camera
# 0.45 m above the base, 0.4 m in front of it, looking 20 deg down along +x, image upright
q0: [0.0, -0.36, 0.0, 0.49, 0.0, -0.38, 0.0]
# target_center: default, 0.45 m along the optical axis at q0 (0.30 m above the base plane)
