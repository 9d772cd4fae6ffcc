# SO-100 of example-robot-data (its URDF as installed: a joint and a link both named gripper),
# a camera on the fixed jaw; the gripper (the moving jaw) is locked (closed).
urdf: package://example-robot-data/robots/so_arm_description/urdf/so100.urdf
# the five arm joints, root to tip; the gripper joint is not listed, so it is locked at 0
joints: [shoulder_pan, shoulder_lift, elbow_flex, wrist_flex, wrist_roll]
camera_link: gripper
# optical frame 10 cm out along the jaw (gripper -y) and 2 cm above it (gripper -x), looking
# along gripper -y, image x along gripper -z (upright with wrist roll 0)
hand_eye: [0, 1, 0, -0.02,  0, 0, -1, -0.1,  -1, 0, 0, 0,  0, 0, 0, 1]
# the arm faces -y in this URDF: shoulder lifted, elbow bent: the camera 0.2 m above the base
# plane, 0.25 m in front of the base (-y), looking 11 deg down along -y, the image upright
q0: [0.0, 0.32, -0.47, 0.01, 0.0]
# target_center: default, 0.45 m along the optical axis at q0 (0.11 m above the base plane)
