"""fjm_control/ros/spin.py: the one spin loop ends on a signal, a finished node or ``until``."""

from __future__ import annotations

import pytest
import rclpy

from fjm_control.ros.protocol import FjmNode
from fjm_control.ros.spin import spin_nodes


@pytest.fixture
def ros():
    rclpy.init(args=["test_spin"])
    nodes = []
    yield nodes
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown()


def make(nodes, name, plain=False, **attrs):
    """A node that speaks the stop protocol (:class:`FjmNode`) with ``attrs`` set, or a plain
    rclpy node, which gets the protocol's defaults."""
    from rclpy.node import Node

    class ProtocolNode(Node, FjmNode):
        pass

    node = rclpy.create_node(name) if plain else ProtocolNode(name)
    for k, v in attrs.items():
        setattr(node, k, v)
    nodes.append(node)
    return node


def test_until_ends_the_loop_and_a_plain_node_gets_the_protocols_defaults(ros):
    calls = []
    make(ros, "plain", plain=True)
    spin_nodes(ros, [], until=lambda: calls.append(1) or len(calls) == 3, period=0.01)
    assert len(calls) == 3


def test_a_finished_node_ends_the_loop_and_every_on_exit_is_called(ros):
    exited = []
    make(ros, "done", finished=True, on_exit=lambda: exited.append("done"))
    make(ros, "other", on_exit=lambda: exited.append("other"))
    spin_nodes(ros, [])
    assert exited == ["done", "other"]


def test_a_received_signal_ends_the_loop_before_until_is_asked(ros):
    exited = []
    make(ros, "node", on_exit=lambda: exited.append(1))
    spin_nodes(ros, [2], until=lambda: pytest.fail("until asked after a signal"))
    assert exited == [1]


def draining_node(nodes, stop, inputs, signal_at=None):
    """A node that drains, fed by a timer: the first ``inputs`` ticks each count as input just
    received (far in the future, so that no pause of a loaded machine ends the drain), the rest
    as none; at tick ``signal_at`` a second signal arrives."""
    node = make(nodes, "drains", drain_quiet_s=0.05, last_input_at=1e12)
    node.ticks, node.exited_after = 0, None

    def tick():
        node.ticks += 1
        node.last_input_at = 1e12 if node.ticks < inputs else -1e12
        if node.ticks == signal_at:
            stop.append(2)

    node.create_timer(0.001, tick)
    node.on_exit = lambda: setattr(node, "exited_after", node.ticks)
    return node


def test_after_a_signal_a_draining_node_takes_input_until_none_comes(ros):
    stop = [2]
    node = draining_node(ros, stop, inputs=20)
    spin_nodes(ros, stop)
    assert node.exited_after is not None and node.exited_after >= 20


def test_a_second_signal_ends_the_drain(ros):
    stop = [2]
    node = draining_node(ros, stop, inputs=10**9, signal_at=5)
    spin_nodes(ros, stop)
    assert node.exited_after is not None and 5 <= node.exited_after < 100


def test_a_missing_or_unparsable_parameter_file_is_named_and_exits_2(domain, tmp_path):
    import subprocess

    from rosgraph import BIN, env_for

    env = env_for(domain, tmp_path)
    missing = tmp_path / "missing.yaml"
    p = subprocess.run([str(BIN / "pd_flc"), "--ros-args", "--params-file", str(missing)], env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and f"cannot read parameter file {missing}" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("pd_flc: [unclosed\n")
    p = subprocess.run([str(BIN / "pd_flc"), "--ros-args", "--params-file", str(bad)], env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "could not be used" in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_an_override_that_names_no_parameter_is_an_error_with_the_parameters_there_are(domain, tmp_path):
    import signal
    import subprocess
    import time

    from rosgraph import BIN, env_for

    env = env_for(domain, tmp_path)
    typo = tmp_path / "typo.yaml"
    typo.write_text("mixer:\n  ros__parameters:\n    polcy: all\n")
    log = tmp_path / "mixer.log"
    with open(log, "w") as f:
        p = subprocess.Popen([str(BIN / "mixer"), "--ros-args", "--params-file", str(typo), "-p", "scheme:=xyz"],
                             env=env, stdout=f, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while "no such parameter" not in log.read_text() and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.1)
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=30)
    text = log.read_text()
    assert "[ERROR]" in text and "polcy, scheme: no such parameter of mixer" in text, text
    assert "policy" in text.split("its parameters:")[1]


class FakePublisher:
    def __init__(self, acked_after, clock):
        self.acked_after, self.clock, self.asked = acked_after, clock, []

    def wait_for_all_acked(self, timeout):
        self.asked.append(timeout.nanoseconds * 1e-9)
        waited = min(self.acked_after, timeout.nanoseconds * 1e-9)
        self.clock[0] += waited
        return self.acked_after <= timeout.nanoseconds * 1e-9


def test_waiting_for_acks_shares_one_budget_and_says_whether_all_came(monkeypatch):
    """Only nodes with ``ack_wait_s`` wait; a reader that never acknowledges costs the rest of
    the wait, not a wait per publisher."""
    from fjm_control.ros import spin

    class Acked(FjmNode):
        def __init__(self, publishers, ack_wait_s=None):
            self.publishers, self.ack_wait_s = publishers, ack_wait_s

    clock = [100.0]
    monkeypatch.setattr(spin.time, "monotonic", lambda: clock[0])
    fast, dead, late = FakePublisher(0.1, clock), FakePublisher(1e9, clock), FakePublisher(0.1, clock)
    other = FakePublisher(0.1, clock)
    nodes = [Acked([fast, dead], 2.0), Acked([late], 2.0), Acked([other])]
    assert spin.wait_for_acks(nodes) is False
    assert fast.asked == [pytest.approx(2.0)] and dead.asked == [pytest.approx(1.9)]
    assert late.asked == [pytest.approx(0.0)] and other.asked == [], "a node without ack_wait_s does not wait"
    assert spin.wait_for_acks([Acked([FakePublisher(0.1, clock)], 2.0)]) is True


def test_a_teardown_that_never_ends_is_cut_short_after_printing_its_stacks():
    import subprocess
    import sys

    from fjm_control.ros.spin import TEARDOWN_CUT

    code = "from fjm_control.ros.spin import bounded_teardown\nwith bounded_teardown(2):\n    while True:\n        pass\n"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == TEARDOWN_CUT, (p.returncode, p.stderr)
    assert "Timeout" in p.stderr and "<string>" in p.stderr, p.stderr


def test_a_teardown_that_ends_leaves_no_bound_behind():
    import subprocess
    import sys

    code = ("import time\nfrom fjm_control.ros.spin import bounded_teardown\nwith bounded_teardown(1):\n    pass\n"
            "time.sleep(2.5)\nprint('alive')\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == "alive" and "Timeout" not in p.stderr, (p.returncode, p.stderr)


def names_in_graph(node) -> set[str]:
    return {n for n, _ in node.get_node_names_and_namespaces()}


class FakeGraph:
    """``get_node_names_and_namespaces`` and the endpoint queries of a node, from two lists
    (names listed, names owning endpoints) that change as the fake clock passes ``at`` s."""

    def __init__(self, clock, phases):
        self.clock, self.phases = clock, phases

    def _now(self):
        return next(p for p in reversed(self.phases) if self.clock[0] >= p[0])

    def get_node_names_and_namespaces(self):
        return [(n, "/") for n in self._now()[1]]

    def get_topic_names_and_types(self):
        return [("/fjm/voltage_cmd", ["sensor_msgs/msg/JointState"])]

    def get_publishers_info_by_topic(self, topic):
        from types import SimpleNamespace

        return [SimpleNamespace(node_name=n) for n in self._now()[2]]

    def get_subscriptions_info_by_topic(self, topic):
        return []


@pytest.mark.parametrize("phases, timeout, want, waited", [
    ([(0.0, ["mixer"], ["mixer"]), (0.3, [], [])], 5.0, True, 0.3),
    ([(0.0, ["mixer"], ["mixer"])], 2.0, False, 2.0),
    ([(0.0, ["mixer"], ["mixer"]), (0.3, ["mixer"], [])], 5.0, True, 0.8),
    ([(0.0, ["mixer"], [])], 0.2, False, 0.2),
    ([(0.0, ["mixer", "pd_flc"], ["mixer", "pd_flc"]), (0.3, ["mixer", "pd_flc"], ["pd_flc"])], 2.0, False, 2.0),
    ([(0.0, ["watcher"], ["watcher"])], 5.0, True, 0.0),
], ids=["left", "stays", "ghost", "ghost-not-yet", "one-ghost-one-alive", "never-there"])
def test_wait_gone_takes_a_name_listed_without_endpoints_for_ghost_s_as_gone(monkeypatch, phases, timeout, want,
                                                                             waited):
    """A ghost (listed, no endpoints) is gone after :data:`GHOST_S`; a name that owns endpoints
    is not gone until it leaves the list, whatever the timeout."""
    from fjm_control.ros import spin

    clock = [0.0]
    monkeypatch.setattr(spin.time, "monotonic", lambda: clock[0])
    monkeypatch.setattr(spin.time, "sleep", lambda s: clock.__setitem__(0, clock[0] + s))
    assert spin.wait_gone(FakeGraph(clock, phases), {"mixer", "pd_flc"}, timeout=timeout) is want
    assert clock[0] == pytest.approx(waited, abs=0.011)


def test_wait_gone_ends_once_a_stopped_peer_has_left_the_graph_and_not_before(domain, ros, tmp_path):
    import subprocess
    import time

    from fjm_control.ros.spin import GHOST_S, _with_endpoints, wait_gone
    from rosgraph import BIN, env_for, stop_processes

    node = make(ros, "watcher")
    with open(tmp_path / "mixer.log", "w") as f:
        p = subprocess.Popen([str(BIN / "mixer")], env=env_for(domain, tmp_path), stdout=f,
                             stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while not _with_endpoints(node, {"mixer"}) and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.05)
        assert "mixer" in names_in_graph(node), (tmp_path / "mixer.log").read_text()
        assert not wait_gone(node, {"mixer", "absent"}, timeout=2 * GHOST_S)
    finally:
        codes = stop_processes({"mixer": p})
    assert codes == {"mixer": 0}
    # Past the 20 s lease: gone even if the goodbye was lost (listed as a ghost, at most).
    assert wait_gone(node, {"mixer", "absent"}, timeout=30.0)
    assert "watcher" in names_in_graph(node)


def test_once_the_launcher_is_gone_a_node_stops_when_its_sources_are_quiet(ros, monkeypatch):
    """The rule of the plant and the recorder (``stops_last``): it goes on until its sources are
    quiet, then stops (the grace is out of reach here, so only quiet sources can end the loop)."""
    from fjm_control.ros import entry, spin

    monkeypatch.setattr(spin, "LOST_GRACE_S", 1e9)
    quiet_after = 5
    node = make(ros, "plant", ticks=0)
    node.create_timer(0.001, lambda: setattr(node, "ticks", node.ticks + 1))
    node.sources_quiet = lambda: node.ticks >= quiet_after
    exited = []
    node.on_exit = lambda: exited.append(node.ticks)
    spin_nodes(ros, [], lost=[entry.LAUNCHER_LOST])
    assert exited and exited[0] >= quiet_after


def test_once_the_launcher_is_gone_sources_that_never_go_quiet_are_waited_for_a_bounded_time(ros, monkeypatch):
    from fjm_control.ros import spin

    monkeypatch.setattr(spin, "LOST_GRACE_S", 0.05)
    exited = []
    make(ros, "plant", sources_quiet=lambda: False, on_exit=lambda: exited.append(1))
    spin_nodes(ros, [], lost=[1])
    assert exited == [1]
    assert spin._quiet_or_late(ros, lost_at=0.0) == "input still arriving 0.05 s later"
    assert spin._quiet_or_late(ros, lost_at=1e18) is None
    assert spin._quiet_or_late([make(ros, "other")], lost_at=1e18) == "its sources quiet"


def test_each_node_writes_its_refused_input_as_it_exits(ros, tmp_path):
    import json

    from fjm_control.ros.spin import write_report

    counted = make(ros, "counts", bad=type("Counter", (), {"counts": {"message layout": 3}})())
    plain = make(ros, "plain")
    write_report(counted, str(tmp_path))
    write_report(plain, str(tmp_path))
    write_report(plain, str(tmp_path / "missing"))
    assert json.loads((tmp_path / "counts.json").read_text()) == {"bad_input": {"message layout": 3}}
    assert json.loads((tmp_path / "plain.json").read_text()) == {"bad_input": {}}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["counts.json", "plain.json"]

