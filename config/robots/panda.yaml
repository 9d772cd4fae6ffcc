# Franka Emika Panda of example-robot-data (its URDF as installed), a wrist camera on the hand.
urdf: package://example-robot-data/robots/panda_description/urdf/panda.urdf
# joints: default, the 7 on the chain base -> panda_hand; the fingers are locked (closed)
camera_link: panda_hand
# optical frame 6 cm beside the fingers (panda_hand +x) and 4 cm out, looking along the fingers,
# image x along the hand's +y (so the image is upright with joint 7 at its usual 0.785)
hand_eye: [0, -1, 0, 0.06,  1, 0, 0, 0,  0, 0, 1, 0.04,  0, 0, 0, 1]
# arm in its vertical plane (joints 1, 3, 5 at 0), elbow up: the camera 0.55 m high, 0.6 m
# in front of the base, looking 40 deg down (the target near 0.94, 0, 0.26), the image upright
q0: [0.0, -0.19, 0.0, -2.3, 0.0, 2.98, 0.785]
# target_center: default, 0.45 m along the optical axis at q0
