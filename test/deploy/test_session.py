"""fjm_control/deploy/session.py: fjm run's own node."""

from __future__ import annotations

import pytest


@pytest.mark.ros
def test_fjm_runs_own_node_is_destroyed_after_the_graph_is_stopped_not_while(domain):
    import rclpy

    from fjm_control.deploy.session import Recording, record as _record

    alive_at_stop = []

    def stop():
        alive_at_stop.append(rclpy.ok())
        return {"absent"}

    _record(lambda r: True, 5.0, Recording(), lambda node: None, stop)
    assert alive_at_stop == [True] and not rclpy.ok()
