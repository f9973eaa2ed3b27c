"""The channels of a fondue log: topic names, schemas, frames and units in one place.

``docs/log-format.md`` is the reference for users; this module is the one the code reads, so
that the writer, ``fondue log inspect``, ``view`` and ``plot`` agree on every name.

Frames (all right-handed, metres, z up in the world):

* ``world`` — the task's world frame.
* ``{arm}/panda_link0`` — an arm's base, placed in ``world`` by the task (static).
* ``{arm}/panda_hand_tcp`` — the measured tool frame (forward kinematics of the measured
  joint positions), a child of the arm's base.
* ``{arm}/target`` — the plan's tool pose at the same instant, a child of the arm's base.
* ``camera/{name}`` — a camera's optical frame (x right, y down, z forward), a child of
  ``world`` on ``/tf`` at each image's time.

Times: every message's MCAP ``log_time`` (and its header/timestamp field) is the run's start
(wall clock, ns since the Unix epoch) plus the sample's time since the start.
"""

from __future__ import annotations

WORLD = "world"

# --- topics (one per arm where the name takes ``arm``) ---------------------------------
TF_STATIC = "/tf_static"  # foxglove.FrameTransforms: world -> {arm}/panda_link0, once at start
TF = "/tf"  # foxglove.FrameTransforms: {arm}/panda_link0 -> tool and -> target, every sample
SCENE = "/scene"  # foxglove.SceneUpdate: scene objects and planned paths (for Foxglove's 3-D panel)
EVENTS = "/events"  # foxglove.Log: run and step events, warnings, errors
EVENT_LEVELS = {0: "unknown", 1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}  # foxglove.Log.level
TIMING = "/controller/timing"  # sensor_msgs/msg/JointState as named scalars, microseconds


def pose_topic(arm: str) -> str:
    """foxglove.PoseInFrame in ``world``: the measured tool pose, every sample."""
    return f"/arms/{arm}/pose"


def target_topic(arm: str) -> str:
    """foxglove.PoseInFrame in ``world``: the plan's tool pose at the same instant."""
    return f"/arms/{arm}/target"


def plan_topic(arm: str) -> str:
    """foxglove.PosesInFrame in ``world``: the whole planned path (knots), once per motion."""
    return f"/arms/{arm}/plan"


def joints_topic(arm: str) -> str:
    """sensor_msgs/msg/JointState: q (rad), dq (rad/s), tau (N m) of the 7 named joints."""
    return f"/arms/{arm}/joint_states"


def error_topic(arm: str) -> str:
    """sensor_msgs/msg/JointState as named scalars: tracking error (m, rad) in ``position``."""
    return f"/arms/{arm}/tracking_error"


def temperature_topic(sensor: str) -> str:
    """sensor_msgs/msg/Temperature: degrees Celsius."""
    return f"/sensors/{sensor}/temperature"


def camera_topic(camera: str, image: str) -> str:
    """A camera's images of one kind (``rgb``, ``depth``, ``segmentation``) or its ``calibration``.

    ``rgb``: foxglove.CompressedImage, PNG. ``depth``: sensor_msgs/msg/Image (ROS 2 CDR),
    ``32FC1``, the optical z in metres, NaN where nothing was seen (REP 118) — ROS 2 rather than
    foxglove.RawImage because Rerun's MCAP loader makes a DepthImage of a single-channel
    sensor_msgs/Image and only an Image of any foxglove.RawImage. ``segmentation``:
    foxglove.RawImage ``mono16``, the stable labels of ``fondue.segmentation``.
    ``calibration``: foxglove.CameraCalibration (K, P, width, height; no distortion)."""
    return f"/cameras/{camera}/{image}"


def camera_frame(camera: str) -> str:
    """A camera's optical frame: x right, y down, z forward; a child of ``world`` on /tf."""
    return f"camera/{camera}"


def located_topic(obj: str, kind: str) -> str:
    """What a recipe's ``locate`` step found of object ``obj``: ``points`` (foxglove.PointCloud
    in ``world``: the segmented depth points it fitted, float32 x, y, z) or ``pose``
    (foxglove.PoseInFrame in ``world``: the estimated pose of the object's frame)."""
    return f"/locate/{obj}/{kind}"


LOCATED_KINDS = ("points", "pose")


#: What Rerun's MCAP loader appends to an image's frame_id to name the image plane (the child
#: frame of the Pinhole it makes of a CameraCalibration; images are drawn in that frame).
IMAGE_PLANE_SUFFIX = "_image_plane"


def image_plane_frame(camera: str) -> str:
    """The frame Rerun draws a camera's images in (the Pinhole's child frame)."""
    return camera_frame(camera) + IMAGE_PLANE_SUFFIX


#: The kinds of image a camera channel holds, in the order they are listed.
CAMERA_IMAGES = ("rgb", "depth", "segmentation")
CALIBRATION = "calibration"
DEPTH_ENCODING = "32FC1"  # sensor_msgs/msg/Image encoding of /cameras/NAME/depth: float32 metres
SEGMENTATION_ENCODING = "mono16"  # foxglove.RawImage encoding of /cameras/NAME/segmentation


def base_frame(arm: str) -> str:
    return f"{arm}/panda_link0"


def tool_frame(arm: str) -> str:
    return f"{arm}/panda_hand_tcp"


def target_frame(arm: str) -> str:
    return f"{arm}/target"


#: Names of the tracking-error scalars, in the order of the message's ``position`` array.
ERROR_NAMES = ("position_error_m", "orientation_error_rad")
def timing_name(arm: str) -> str:
    """Name of an arm's controller compute time (µs) in the /controller/timing message."""
    return f"{arm}/control_step_us"

# --- metadata records (MCAP Metadata: string -> string maps) ----------------------------
META_RUN = "fondue.run"  # at the start: command line, versions, git commit, task name, ...
META_TASK = "fondue.task"  # at the start: the task (or recipe) file: path and text
META_PLAN = "fondue.plan"  # at the start: the plan summary as `fondue plan` prints it
META_SUMMARY = "fondue.summary"  # at a clean close: duration, steps, error figures, errors
META_REPORT = "fondue.report"  # at a clean close, when the run gives one: the run report JSON
META_SEGMENTATION = "fondue.segmentation"  # the segmentation's labels: "0": "nothing", "1": ..., the last holds

#: Attachment holding the plan file (JSON, knot resolution).
PLAN_ATTACHMENT = "plan.json"

PROFILE = "fondue"
LOG_FORMAT_VERSION = "1"

# --- ROS 2 message definitions (concatenated, as ROS 2 bags store them) -----------------
_HEADER = """================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_STATE_DEF = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
""" + _HEADER

TEMPERATURE = "sensor_msgs/msg/Temperature"
TEMPERATURE_DEF = """std_msgs/Header header
float64 temperature
float64 variance
""" + _HEADER

IMAGE = "sensor_msgs/msg/Image"
IMAGE_DEF = """std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data
""" + _HEADER
