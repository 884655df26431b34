"""HeardNodes: which nodes' /rosout records have arrived, under the node names clients use."""

from rcl_interfaces.msg import Log

from fjm_control.ros.first_call import HeardNodes
from fjm_control.ros.qos import ROSOUT_QOS


class FakeNode:
    def __init__(self):
        self.subscriptions = []

    def create_subscription(self, msg_type, topic, callback, qos):
        self.subscriptions.append((msg_type, topic, callback, qos))


def test_a_node_is_heard_once_one_of_its_records_arrives_under_its_logger_name():
    node = FakeNode()
    heard = HeardNodes(node)
    [(msg_type, topic, callback, qos)] = node.subscriptions
    assert (msg_type, topic, qos) == (Log, "/rosout", ROSOUT_QOS)
    assert "fjm_driver" not in heard
    callback(Log(name="fjm_driver", msg="ready"))
    callback(Log(name="rig.plant_sim", msg="ready"))
    assert "fjm_driver" in heard and "/fjm_driver" in heard
    assert "/rig/plant_sim" in heard and "plant_sim" not in heard


def test_the_reader_matches_rcls_rosout_publisher_so_earlier_records_still_arrive():
    from rclpy.qos import qos_profile_rosout_default

    for policy in ("reliability", "durability", "history", "depth"):
        assert getattr(ROSOUT_QOS, policy) == getattr(qos_profile_rosout_default, policy), policy
