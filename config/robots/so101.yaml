# SO-101 of example-robot-data (its URDF as installed: joints listed tip first), a camera at
# the gripper's tip; the gripper is locked (closed).
urdf: package://example-robot-data/robots/so_arm_description/urdf/so101.urdf
# the five arm joints, root to tip; the gripper joint is not listed, so it is locked at 0
joints: [shoulder_pan, shoulder_lift, elbow_flex, wrist_flex, wrist_roll]
camera_link: gripper_frame_link
# optical frame 2 cm above the gripper's axis (gripper_frame_link -x) and 1 cm in front of
# its tip, looking along gripper_frame_link +z, image x along its -y (upright, wrist roll 0)
hand_eye: [0, 1, 0, -0.02,  -1, 0, 0, 0,  0, 0, 1, 0.01,  0, 0, 0, 1]
# shoulder back, elbow and wrist bent forward: the camera 0.22 m above the base plane, 0.25 m
# in front of the base, looking 11 deg down along +x, the image upright
q0: [0.0, -1.33, 0.81, 0.71, 0.0]
# target_center: default, 0.45 m along the optical axis at q0 (0.14 m above the base plane)
