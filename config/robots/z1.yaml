# Unitree Z1 of example-robot-data (its URDF as installed), written from the README's recipe
# "On your own arm" alone, a camera on the flange.
urdf: package://example-robot-data/robots/z1_description/urdf/z1.urdf
# the six arm joints; the gripper (jointGripper) is not listed, so it is locked at 0 (closed)
joints: [joint1, joint2, joint3, joint4, joint5, joint6]
camera_link: link06
# optical frame 5 cm along the flange (link06 +x) and 3 cm above it, looking along link06 +x,
# image x along link06 -y and image y along link06 -z (upright with the wrist at 0)
hand_eye: [0, 0, 1, 0.05,  -1, 0, 0, 0,  0, -1, 0, 0.03,  0, 0, 0, 1]
# shoulder forward, elbow bent back, the pitch joints 2-4 summing to 0 (1.2 - 1.0 - 0.2): the
# camera 0.47 m above the base, 0.27 m in front of it, looking level along +x, image upright
q0: [0.0, 1.2, -1.0, -0.2, 0.0, 0.0]
# target_center, target_plane: default, 0.45 m along the optical axis at q0, in the image plane
