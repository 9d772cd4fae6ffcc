"""Default topic names (every one remappable) and what each carries.

One place for the names the nodes, the recorder and the analysis share.
"""

# History (keep last) of the per-period reliable publishers. A sample a reader missed (a full
# shared-memory port, a descheduled process) is resent after the writer's next heartbeat
# (50 ms, config/fastdds.xml) only while it is still in the writer's history: 10 samples are
# only 50 ms of a lockstep loop at 2x real time, too few to outlast a heartbeat with margin;
# 100 are 0.33 s at 3x. Not the camera frames (768 kB each).
PERIOD_DEPTH = 100

# inputs from the robot and camera
JOINT_STATES = "/joint_states"  # sensor_msgs/JointState
IMAGE = "/camera/image_raw"  # sensor_msgs/Image
CAMERA_INFO = "/camera/camera_info"  # sensor_msgs/CameraInfo
# vision -> controller
FEATURE = "/vtrack/feature"  # geometry_msgs/PointStamped: x = u, y = v [px]; stamp = image stamp
DEBUG_IMAGE = "/vtrack/debug_image"  # sensor_msgs/Image
# controller -> robot
EFFORT_COMMAND = "/vtrack/effort_command"  # sensor_msgs/JointState: name, effort [N m]
EFFORT_CONTROLLER = "/effort_controller/commands"  # std_msgs/Float64MultiArray, `joints` order
# controller state, for recording and analysis
IMAGE_ERROR = "/vtrack/image_error"  # geometry_msgs/Vector3Stamped: x = du, y = dv [px]
S_Y = "/vtrack/s_y"  # geometry_msgs/Vector3Stamped: x, y [px/s]
XI = "/vtrack/xi"  # geometry_msgs/Vector3Stamped: observer error xi (x, y)
Z_HAT = "/vtrack/z_hat"  # geometry_msgs/Vector3Stamped: x = estimated depth z_hat [m]
OBJECT_ESTIMATE = "/vtrack/object_estimate"  # geometry_msgs/PointStamped: x_hat, base frame
PHI_HAT = "/vtrack/phi_hat"  # std_msgs/Float64MultiArray: estimated dynamic parameters
TIMING = "/vtrack/timing"  # geometry_msgs/Vector3Stamped: x = step compute [s],
#                            y = period since last step [s], z = feature age [s]
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray
# simulation only
GROUND_TRUTH = "/vtrack/ground_truth/object"  # geometry_msgs/PointStamped, base frame
CLOCK = "/clock"  # rosgraph_msgs/Clock

# the message type of each topic above
TYPES = {
    JOINT_STATES: "sensor_msgs/msg/JointState",
    IMAGE: "sensor_msgs/msg/Image",
    CAMERA_INFO: "sensor_msgs/msg/CameraInfo",
    FEATURE: "geometry_msgs/msg/PointStamped",
    DEBUG_IMAGE: "sensor_msgs/msg/Image",
    EFFORT_COMMAND: "sensor_msgs/msg/JointState",
    EFFORT_CONTROLLER: "std_msgs/msg/Float64MultiArray",
    IMAGE_ERROR: "geometry_msgs/msg/Vector3Stamped",
    S_Y: "geometry_msgs/msg/Vector3Stamped",
    XI: "geometry_msgs/msg/Vector3Stamped",
    Z_HAT: "geometry_msgs/msg/Vector3Stamped",
    OBJECT_ESTIMATE: "geometry_msgs/msg/PointStamped",
    PHI_HAT: "std_msgs/msg/Float64MultiArray",
    TIMING: "geometry_msgs/msg/Vector3Stamped",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    GROUND_TRUTH: "geometry_msgs/msg/PointStamped",
    CLOCK: "rosgraph_msgs/msg/Clock",
}

RECORDED = (
    JOINT_STATES,
    CAMERA_INFO,
    FEATURE,
    EFFORT_COMMAND,
    GROUND_TRUTH,
    IMAGE_ERROR,
    S_Y,
    XI,
    Z_HAT,
    OBJECT_ESTIMATE,
    PHI_HAT,
    TIMING,
    DIAGNOSTICS,
)
