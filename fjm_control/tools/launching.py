"""Launch descriptions of the schemes for ``ros2 launch`` (needs ``launch``/``launch_ros``).

Each mirrors ``fjm run --scheme X`` in real-time mode: the same nodes, the
scheme's parameter file (or ``params_file:=``), the same overrides and fjm's Fast
DDS profile (``config/fastdds.xml``, unless ``FASTDDS_DEFAULT_PROFILES_FILE`` is set),
except that there is no recorder, so the plant waits for one reader fewer. The nodes are tied to
the ``ros2 launch`` process that reads the file (:mod:`fjm_control.ros.lifeline`): killed, it
takes its graph with it.
"""

from __future__ import annotations

import os

from fjm_control.core.graph import SCHEME_NODES, sample_readers
from fjm_control.ros import lifeline
from fjm_control.tools.run import REALTIME_LEAD_S

PACKAGE = "fjm_control"


def overrides(scheme: str) -> dict[str, dict[str, object]]:
    """Per-node parameters set on top of the parameter file."""
    readers = sample_readers(scheme) + 1
    return {"plant_sim": {"wait_for_subscribers": readers}, "reference": {"start_delay": REALTIME_LEAD_S}}


def describe(scheme: str):
    """The ``LaunchDescription`` of ``scheme``."""
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    default = os.path.join(get_package_share_directory(PACKAGE), "config", f"{scheme}.yaml")
    params_file = LaunchConfiguration("params_file")
    extra = overrides(scheme)
    actions = [DeclareLaunchArgument("params_file", default_value=default,
                                     description=f"ROS parameter file for the {scheme} nodes"),
               SetEnvironmentVariable(lifeline.ENV, lifeline.child_env({})[lifeline.ENV])]
    if not os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        profile = os.path.join(get_package_share_directory(PACKAGE), "config", "fastdds.xml")
        actions.append(SetEnvironmentVariable("FASTDDS_DEFAULT_PROFILES_FILE", profile))
    for name in SCHEME_NODES[scheme]:
        parameters = [params_file] + ([extra[name]] if name in extra else [])
        actions.append(Node(package=PACKAGE, executable=name, name=name, output="screen",
                            parameters=parameters))
    return LaunchDescription(actions)
