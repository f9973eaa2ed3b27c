"""The Franka Control Interface (FCI) wire format that libfranka 0.21 speaks (protocol v10).

Written from the public description of the protocol (libfranka-common's
``research_interface/robot/service_types.h`` and ``rbk_types.h``, Apache-2.0) and checked
against what the real pylibfranka client sends and accepts (``tests/test_fci_protocol.py``
fails loudly when an upgrade changes a size).

* **TCP, port 1337**: request/response commands. Every message starts with a 12-byte header
  ``{command: u32, command_id: u32, size: u32}`` (size includes the header); a response carries
  the command and id of its request. Statuses are one byte.
* **UDP**: the robot streams :data:`ROBOT_STATE` (1377 bytes, float32 arrays) every 1 ms to the
  port the client named in Connect, with a rising ``message_id`` that is the robot time in ms;
  during a motion the client answers each state with a :data:`ROBOT_COMMAND` (371 bytes,
  float64) that echoes the ``message_id`` of the state it answers.

Everything is packed little-endian, no padding. The state and the command are NumPy
structured dtypes, so that one preallocated record is filled in place and sent as a buffer.
"""

from __future__ import annotations

import enum
import struct

import numpy as np

#: The protocol version of libfranka 0.21 (Connect carries it both ways).
VERSION = 10
#: libfranka connects to this TCP port only (so one robot per IP address).
COMMAND_PORT = 1337
#: The libfranka version this layout was written for and checked against.
LIBFRANKA_VERSION = "0.21.3"
#: The robot system versions and libfranka versions of each robot server (protocol) version,
#: from libfranka's compatibility table (docs/compatibility_with_images.rst of libfranka 0.21):
#: libfranka 0.21 speaks v10 only, i.e. an FR3 with robot system 5.9.0 or newer. The Panda
#: (Franka Emika Robot, FER) ends with system 4.2.x (server v5, libfranka 0.9.x); systems from
#: 5.2.0 are the FR3's (Franka's FCI compatibility page: ">= 5.2.0 (FR3)").
SERVER_VERSIONS = {
    10: "robot system >= 5.9.0 (FR3), libfranka >= 0.18.0",
    9: "robot system >= 5.7.2 < 5.9.0 (FR3), libfranka >= 0.15.0 < 0.18.0",
    8: "robot system >= 5.7.0 < 5.7.2 (FR3), libfranka >= 0.14.1 < 0.15.0",
    7: "robot system >= 5.5.0 < 5.7.0 (FR3), libfranka >= 0.13.3 < 0.14.1",
    6: "robot system >= 5.2.0 < 5.5.0 (FR3), libfranka >= 0.10.0 < 0.13.3",
    5: "robot system >= 4.2.1 < 5.2.0 (Panda/FER), libfranka >= 0.9.1 < 0.10.0",
    4: "robot system >= 4.0.0 < 4.2.1 (Panda/FER), libfranka >= 0.8.0 < 0.9.1",
    3: "robot system >= 1.3.0 < 4.0.0 (Panda/FER), libfranka >= 0.5.0 < 0.8.0",
}


class Command(enum.IntEnum):
    """TCP command numbers (``research_interface::robot::Command``)."""

    CONNECT = 0
    MOVE = 1
    STOP_MOVE = 2
    SET_COLLISION_BEHAVIOR = 3
    SET_JOINT_IMPEDANCE = 4
    SET_CARTESIAN_IMPEDANCE = 5
    SET_GUIDING_MODE = 6
    SET_EE_TO_K = 7
    SET_NE_TO_EE = 8
    SET_LOAD = 9
    AUTOMATIC_ERROR_RECOVERY = 10
    GET_ROBOT_MODEL = 11


#: {command: u32, command_id: u32, size: u32}
HEADER = struct.Struct("<III")

#: Connect request {version: u16, udp_port: u16}; response {status: u8, version: u16}.
CONNECT_REQUEST = struct.Struct("<HH")
CONNECT_RESPONSE = struct.Struct("<BH")


class ConnectStatus(enum.IntEnum):
    SUCCESS = 0
    INCOMPATIBLE_LIBRARY_VERSION = 1


class MoveControllerMode(enum.IntEnum):
    """``Move::ControllerMode`` (u32 in the Move request)."""

    JOINT_IMPEDANCE = 0
    CARTESIAN_IMPEDANCE = 1
    EXTERNAL_CONTROLLER = 2


class MoveMotionGeneratorMode(enum.IntEnum):
    """``Move::MotionGeneratorMode`` (u32 in the Move request)."""

    JOINT_POSITION = 0
    JOINT_VELOCITY = 1
    CARTESIAN_POSITION = 2
    CARTESIAN_VELOCITY = 3
    NONE = 4


#: Move request: controller mode, motion generator mode (u32 each), the maximum path and
#: goal-pose deviations (3 float64 each: translation, rotation, elbow), then 57 bytes that
#: libfranka 0.21 adds (zeros for the control interfaces fondue uses; not interpreted).
MOVE_REQUEST_HEAD = struct.Struct("<II3d3d")
#: Payload size of the Move request that libfranka 0.21.3 sends (after the 12-byte header).
MOVE_REQUEST_SIZE = 113


class MoveStatus(enum.IntEnum):
    SUCCESS = 0
    MOTION_STARTED = 1
    PREEMPTED = 2
    PREEMPTED_DUE_TO_ACTIVATED_SAFETY_FUNCTIONS = 3
    COMMAND_REJECTED_DUE_TO_ACTIVATED_SAFETY_FUNCTIONS = 4
    COMMAND_NOT_POSSIBLE_REJECTED = 5
    START_AT_SINGULAR_POSE_REJECTED = 6
    INVALID_ARGUMENT_REJECTED = 7
    REFLEX_ABORTED = 8
    EMERGENCY_ABORTED = 9
    INPUT_ERROR_ABORTED = 10
    ABORTED = 11


class StopMoveStatus(enum.IntEnum):
    SUCCESS = 0
    COMMAND_NOT_POSSIBLE_REJECTED = 1
    COMMAND_REJECTED_DUE_TO_ACTIVATED_SAFETY_FUNCTIONS = 2
    EMERGENCY_ABORTED = 3
    REFLEX_ABORTED = 4
    ABORTED = 5


class SetterStatus(enum.IntEnum):
    """The status of every setter (``GetterSetterCommandBase``)."""

    SUCCESS = 0
    COMMAND_NOT_POSSIBLE_REJECTED = 1
    INVALID_ARGUMENT_REJECTED = 2
    COMMAND_REJECTED_DUE_TO_ACTIVATED_SAFETY_FUNCTIONS = 3


class RecoveryStatus(enum.IntEnum):
    SUCCESS = 0
    COMMAND_NOT_POSSIBLE_REJECTED = 1
    COMMAND_REJECTED_DUE_TO_ACTIVATED_SAFETY_FUNCTIONS = 2
    MANUAL_ERROR_RECOVERY_REQUIRED_REJECTED = 3
    REFLEX_ABORTED = 4
    EMERGENCY_ABORTED = 5
    ABORTED = 6


#: Payload sizes (bytes after the header) of the setter requests.
SETTER_PAYLOAD = {
    Command.SET_COLLISION_BEHAVIOR: 4 * 7 * 8 + 4 * 6 * 8,  # torque acc/nominal lo/hi, force ...
    Command.SET_JOINT_IMPEDANCE: 7 * 8,
    Command.SET_CARTESIAN_IMPEDANCE: 6 * 8,
    Command.SET_GUIDING_MODE: 6 + 1,
    Command.SET_EE_TO_K: 16 * 8,
    Command.SET_NE_TO_EE: 16 * 8,
    Command.SET_LOAD: 8 + 3 * 8 + 9 * 8,
}


class RobotMode(enum.IntEnum):
    """``robot_mode`` in the state (u8)."""

    OTHER = 0
    IDLE = 1
    MOVE = 2
    GUIDING = 3
    REFLEX = 4
    USER_STOPPED = 5
    AUTOMATIC_ERROR_RECOVERY = 6


class MotionGeneratorMode(enum.IntEnum):
    """``motion_generator_mode`` in the state (u8; not the Move request's numbering)."""

    IDLE = 0
    JOINT_POSITION = 1
    JOINT_VELOCITY = 2
    CARTESIAN_POSITION = 3
    CARTESIAN_VELOCITY = 4
    NONE = 5


class ControllerMode(enum.IntEnum):
    """``controller_mode`` in the state (u8)."""

    JOINT_IMPEDANCE = 0
    CARTESIAN_IMPEDANCE = 1
    EXTERNAL_CONTROLLER = 2
    OTHER = 3


#: The Move request's motion generator mode as the state reports it once running.
STATE_MOTION_MODE = {
    MoveMotionGeneratorMode.JOINT_POSITION: MotionGeneratorMode.JOINT_POSITION,
    MoveMotionGeneratorMode.JOINT_VELOCITY: MotionGeneratorMode.JOINT_VELOCITY,
    MoveMotionGeneratorMode.CARTESIAN_POSITION: MotionGeneratorMode.CARTESIAN_POSITION,
    MoveMotionGeneratorMode.CARTESIAN_VELOCITY: MotionGeneratorMode.CARTESIAN_VELOCITY,
    MoveMotionGeneratorMode.NONE: MotionGeneratorMode.NONE,
}
STATE_CONTROLLER_MODE = {
    MoveControllerMode.JOINT_IMPEDANCE: ControllerMode.JOINT_IMPEDANCE,
    MoveControllerMode.CARTESIAN_IMPEDANCE: ControllerMode.CARTESIAN_IMPEDANCE,
    MoveControllerMode.EXTERNAL_CONTROLLER: ControllerMode.EXTERNAL_CONTROLLER,
}

#: The 41 error flags of the state (``errors`` and ``reflex_reason``), in wire order, named
#: as libfranka prints them (``str(state.current_errors)``; the tests check the order against
#: the client). pylibfranka's attribute names are the same in lower case, without ``_flag``.
ERROR_NAMES: tuple[str, ...] = (
    "joint_position_limits_violation",
    "cartesian_position_limits_violation",
    "self_collision_avoidance_violation",
    "joint_velocity_violation",
    "cartesian_velocity_violation",
    "force_control_safety_violation",
    "joint_reflex",
    "cartesian_reflex",
    "max_goal_pose_deviation_violation",
    "max_path_pose_deviation_violation",
    "cartesian_velocity_profile_safety_violation",
    "joint_position_motion_generator_start_pose_invalid",
    "joint_motion_generator_position_limits_violation",
    "joint_motion_generator_velocity_limits_violation",
    "joint_motion_generator_velocity_discontinuity",
    "joint_motion_generator_acceleration_discontinuity",
    "cartesian_position_motion_generator_start_pose_invalid",
    "cartesian_motion_generator_elbow_limit_violation",
    "cartesian_motion_generator_velocity_limits_violation",
    "cartesian_motion_generator_velocity_discontinuity",
    "cartesian_motion_generator_acceleration_discontinuity",
    "cartesian_motion_generator_elbow_sign_inconsistent",
    "cartesian_motion_generator_start_elbow_invalid",
    "force_controller_desired_force_tolerance_violation",
    "start_elbow_sign_inconsistent",
    "communication_constraints_violation",
    "power_limit_violation",
    "cartesian_motion_generator_joint_position_limits_violation",
    "cartesian_motion_generator_joint_velocity_limits_violation",
    "cartesian_motion_generator_joint_velocity_discontinuity",
    "cartesian_motion_generator_joint_acceleration_discontinuity",
    "cartesian_position_motion_generator_invalid_frame_flag",
    "controller_torque_discontinuity",
    "joint_p2p_insufficient_torque_for_planning",
    "tau_J_range_violation",
    "instability_detected",
    "joint_move_in_wrong_direction",
    "cartesian_spline_motion_generator_violation",
    "joint_via_motion_generator_planning_joint_limit_violation",
    "base_acceleration_initialization_timeout",
    "base_acceleration_invalid_reading",
)
N_ERRORS = 41
ERROR_INDEX = {name: i for i, name in enumerate(ERROR_NAMES)}

_F = "<f4"
_D = "<f8"

#: The UDP robot state (``research_interface::robot::RobotState``), 1377 bytes.
ROBOT_STATE = np.dtype([
    ("message_id", "<u8"),
    ("O_T_EE", _F, 16), ("O_T_EE_d", _F, 16), ("F_T_EE", _F, 16), ("EE_T_K", _F, 16),
    ("F_T_NE", _F, 16), ("NE_T_EE", _F, 16),
    ("m_ee", _F), ("I_ee", _F, 9), ("F_x_Cee", _F, 3),
    ("m_load", _F), ("I_load", _F, 9), ("F_x_Cload", _F, 3),
    ("elbow", _F, 2), ("elbow_d", _F, 2),
    ("tau_J", _F, 7), ("tau_J_d", _F, 7), ("dtau_J", _F, 7),
    ("q", _F, 7), ("q_d", _F, 7), ("dq", _F, 7), ("dq_d", _F, 7), ("ddq_d", _F, 7),
    ("joint_contact", _F, 7), ("cartesian_contact", _F, 6),
    ("joint_collision", _F, 7), ("cartesian_collision", _F, 6),
    ("tau_ext_hat_filtered", _F, 7), ("O_F_ext_hat_K", _F, 6), ("K_F_ext_hat_K", _F, 6),
    ("O_dP_EE_d", _F, 6), ("O_ddP_O", _F, 3),
    ("elbow_c", _F, 2), ("delbow_c", _F, 2), ("ddelbow_c", _F, 2),
    ("O_T_EE_c", _F, 16), ("O_dP_EE_c", _F, 6), ("O_ddP_EE_c", _F, 6),
    ("theta", _F, 7), ("dtheta", _F, 7),
    ("accelerometer_top", _F, (6, 3)), ("accelerometer_bottom", _F, (6, 3)),
    ("motion_generator_mode", "u1"), ("controller_mode", "u1"),
    ("errors", "u1", N_ERRORS), ("reflex_reason", "u1", N_ERRORS),
    ("robot_mode", "u1"), ("control_command_success_rate", _F),
])

#: The UDP robot command (``research_interface::robot::RobotCommand``), 371 bytes.
ROBOT_COMMAND = np.dtype([
    ("message_id", "<u8"),
    ("q_c", _D, 7), ("dq_c", _D, 7), ("O_T_EE_c", _D, 16), ("O_dP_EE_c", _D, 6),
    ("elbow_c", _D, 2), ("valid_elbow", "u1"), ("motion_generation_finished", "u1"),
    ("tau_J_d", _D, 7), ("torque_command_finished", "u1"),
])

ROBOT_STATE_SIZE = 1377
ROBOT_COMMAND_SIZE = 371
assert ROBOT_STATE.itemsize == ROBOT_STATE_SIZE, ROBOT_STATE.itemsize
assert ROBOT_COMMAND.itemsize == ROBOT_COMMAND_SIZE, ROBOT_COMMAND.itemsize


def header(command: int, command_id: int, payload_size: int) -> bytes:
    """The 12-byte TCP header of a message with ``payload_size`` bytes after it."""
    return HEADER.pack(int(command), int(command_id), HEADER.size + int(payload_size))


def column_major(T: np.ndarray) -> np.ndarray:
    """A 4×4 homogeneous transform as the 16 numbers of the wire (column-major)."""
    return np.asarray(T, float).reshape(4, 4).T.reshape(16)


def from_column_major(a) -> np.ndarray:
    """The 4×4 transform of 16 column-major numbers."""
    return np.asarray(a, float).reshape(4, 4).T.copy()
