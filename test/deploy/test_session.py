"""fjm_control/deploy/session.py: fjm run's own node."""

from __future__ import annotations

import pytest


@pytest.mark.ros
def test_fjm_runs_own_node_is_destroyed_after_the_graph_is_stopped_not_while(domain):
    from fjm_control.deploy.session import Recording, record as _record

    alive_at_stop = []
    contexts = []

    def stop():
        alive_at_stop.append(contexts[0].ok())
        return {"absent"}

    def on_tick(node):
        if node is not None:
            contexts.append(node.context)

    _record(lambda r: True, 5.0, Recording(), on_tick, stop)
    assert alive_at_stop == [True] and not contexts[0].ok()


@pytest.mark.ros
def test_a_reader_left_to_the_caller_is_handed_over_alive(domain):
    from fjm_control.deploy.session import Recording, record as _record

    left: list = []
    _record(lambda r: True, 5.0, Recording(), lambda node: None, lambda: {"absent"}, left)
    (node,) = left
    assert node.context.ok()
    node.destroy_node()
    node.context.try_shutdown()
    assert not node.context.ok()
