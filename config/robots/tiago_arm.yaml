# PAL TIAGo of example-robot-data (tiago_no_hand, its URDF as installed), its 7-joint arm with
# a camera on the tool flange; torso, head and wheels are locked (torso down, head level).
urdf: package://example-robot-data/robots/tiago_description/robots/tiago_no_hand.urdf
joints: [arm_1_joint, arm_2_joint, arm_3_joint, arm_4_joint, arm_5_joint, arm_6_joint, arm_7_joint]
camera_link: arm_tool_link
# optical frame 3 cm off the flange axis (arm_tool_link +y) and 2 cm in front of it, looking
# along arm_tool_link +x, image x along its +z
hand_eye: [0, 0, 1, 0.02,  0, -1, 0, 0.03,  1, 0, 0, 0,  0, 0, 0, 1]
# arm forward of the robot, elbow bent: the camera 0.75 m above the floor, 0.6 m in front of the
# base and 0.2 m to its right, looking 17 deg down along +x, the image upright
q0: [0.41, -0.32, -1.92, 1.93, -0.99, -0.97, 0.75]
# target_center: default, 0.45 m along the optical axis at q0 (0.62 m above the floor)
