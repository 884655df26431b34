"""Topic names, joint names and message types of the fjm graph (pure data, no rclpy)."""

from __future__ import annotations

JOINT_STATES = "/fjm/joint_states"
REFERENCE = "/fjm/reference"
REFERENCE_SHAPED = "/fjm/reference_shaped"
VOLTAGE_CMD = "/fjm/voltage_cmd"
CMD_PREFIX = "/fjm/cmd/"
JOINT_NAMES = ("hub", "deflection")
CONTROLLERS = ("pd_flc", "nc_flc")

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
SCHEDULE_TYPE = "std_msgs/msg/Float64MultiArray"

TOPIC_TYPES: dict[str, str] = {
    JOINT_STATES: JOINT_STATE_TYPE,
    REFERENCE: SCHEDULE_TYPE,
    REFERENCE_SHAPED: JOINT_STATE_TYPE,
    **{CMD_PREFIX + name: JOINT_STATE_TYPE for name in CONTROLLERS},
    VOLTAGE_CMD: JOINT_STATE_TYPE,
}
"""Every topic of the graph and its type: what the recorder records by default."""
