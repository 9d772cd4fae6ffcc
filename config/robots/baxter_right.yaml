# Rethink Baxter of example-robot-data (its URDF as installed), its right arm with a camera at
# the hand camera's place; the left arm, the head and the grippers are locked (at 0).
urdf: package://example-robot-data/robots/baxter_description/urdf/baxter.urdf
joints: [right_s0, right_s1, right_e0, right_e1, right_w0, right_w1, right_w2]
camera_link: right_hand_camera_link
# optical frame 3 cm off the hand's axis (right_hand_camera_link -x) and 2 cm in front of it,
# looking along the hand (right_hand_camera_link +z), image x along its -y
hand_eye: [0, 1, 0, -0.03,  -1, 0, 0, 0,  0, 0, 1, 0.02,  0, 0, 0, 1]
# elbow bent, the hand reaching forward: the camera 0.2 m above the base frame, 0.7 m in front
# of it and 0.3 m to the right, looking 20 deg down along +x, the image upright
q0: [-0.29, -0.33, 0.98, 2.26, -0.09, -1.0, 0.57]
# target_center: default, 0.45 m along the optical axis at q0
