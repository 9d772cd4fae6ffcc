# Universal Robots UR10 of example-robot-data (its URDF as installed), a camera on the flange.
urdf: package://example-robot-data/robots/ur_description/urdf/ur10_robot.urdf
# joints: default, the 6 on the chain base -> tool0
camera_link: tool0
# optical frame 3 cm off the flange axis (tool0 +y) and 2 cm in front of it, looking along
# tool0 +z, turned half a turn about it (so the image is upright with wrist 3 at 0)
hand_eye: [-1, 0, 0, 0,  0, -1, 0, 0.03,  0, 0, 1, 0.02,  0, 0, 0, 1]
# UR5's pose: elbow up, upper arm near vertical, forearm forward: the camera 0.66 m above the
# base plane and 0.55 m in front of the base, looking level along +x, the image upright
q0: [-0.03, -1.8, 1.77, 0.03, 1.54, 0.0]
# target_center: default, 0.45 m along the optical axis at q0
