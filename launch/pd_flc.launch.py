"""``fjm run --scheme pd_flc``, real-time mode, as a launch file: PD-FLC alone (paper Section IV-A).

    ros2 launch fjm_control pd_flc.launch.py [params_file:=/path/to/params.yaml]

Needs a ROS 2 installation with ``launch`` and ``launch_ros`` (not on PyPI: use ``fjm run`` there);
the nodes, their settings and their environment are those of ``fjm run`` (``fjm_control.deploy.launching``).
"""

from fjm_control.deploy.launching import describe


def generate_launch_description():
    return describe("pd_flc")
