"""Launch descriptions of the schemes for ``ros2 launch`` (needs ``launch``/``launch_ros``).

Each starts what ``fjm run --scheme X`` starts in real time, from the same plan
(:func:`fjm_control.deploy.plan.launches`): the same nodes with the same parameter files and the
same values set over them (the scheme's wiring, the margins from its delay margin, the start
delay), the same transport (:func:`fjm_control.deploy.environment.transport_env`) and the same
real-time policy. What only ``fjm run`` has is left out: its own joint-state reader (so the plant
waits for one reader fewer), its recorder, its log directory and its private ``ROS_DOMAIN_ID``
(a launch keeps the caller's domain). The nodes are tied to the ``ros2 launch`` process that
reads the file (:mod:`fjm_control.ros.lifeline`): killed, it takes its graph with it.
"""

from __future__ import annotations

import os
import pathlib

from fjm_control.deploy.environment import policy, transport_env
from fjm_control.deploy.plan import Launch, launches
from fjm_control.deploy.spec import RunSpec, resolve
from fjm_control.ros import lifeline

PACKAGE = "fjm_control"


def plan(scheme: str, params_file: str | None = None, environ: dict[str, str] | None = None
         ) -> tuple[dict[str, str], list[Launch]]:
    """The variables every node of ``scheme``'s launch gets, and its nodes (``params_file`` in
    place of the scheme's file); ValueError for what ``fjm run`` would refuse."""
    environ = dict(os.environ if environ is None else environ)
    spec = RunSpec(scheme, None, params=pathlib.Path(params_file) if params_file else None)
    r = resolve(spec)
    pol = policy(None, False, None, None, False, environ)
    common = transport_env(None, environ) | pol.process_env() | lifeline.child_env({})
    return common, launches(r, {n: pol.node_env(n) for n in spec.nodes})


def describe(scheme: str):
    """The ``LaunchDescription`` of ``scheme``; ``params_file:=`` replaces its parameter file."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def nodes(context):
        given = LaunchConfiguration("params_file").perform(context)
        common, items = plan(scheme, given if given else None)
        actions = [SetEnvironmentVariable(k, v) for k, v in common.items()]
        for item in items:
            actions.append(Node(package=PACKAGE, executable=item.name, name=item.name, output="screen",
                                parameters=[*item.params, item.sets], additional_env=item.env))
        return actions

    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value="",
                              description=f"ROS parameter file in place of the {scheme} scheme's"),
        OpaqueFunction(function=nodes),
    ])
