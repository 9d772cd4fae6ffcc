# Rethink Baxter of example-robot-data (its URDF as installed), its left arm with a camera at
# the hand camera's place; the right arm, the head and the grippers are locked (at 0).
urdf: package://example-robot-data/robots/baxter_description/urdf/baxter.urdf
joints: [left_s0, left_s1, left_e0, left_e1, left_w0, left_w1, left_w2]
camera_link: left_hand_camera_link
# optical frame 3 cm off the hand's axis (left_hand_camera_link +x) and 2 cm in front of it,
# looking along the hand (left_hand_camera_link +z), image x along its +y
hand_eye: [0, -1, 0, 0.03,  1, 0, 0, 0,  0, 0, 1, 0.02,  0, 0, 0, 1]
# elbow bent, the hand reaching forward: the camera 0.2 m above the base frame, 0.7 m in front
# of it and 0.3 m to the left, looking 20 deg down along +x, the image upright
q0: [0.28, -0.41, -1.0, 2.26, 0.03, -0.97, -0.61]
# target_center: default, 0.45 m along the optical axis at q0
