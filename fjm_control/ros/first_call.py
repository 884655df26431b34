"""A client's first request answered: wait until the server has matched the client, not only the
reverse.

rmw_fastrtps sends a service reply only once the server's reply writer has matched the client's
reply reader, and waits for that at most the writer's ``max_blocking_time`` (100 ms by default):
a reply due sooner is dropped, the server warns "failed to send response (timeout)" and the
client waits forever. ``Client.service_is_ready()`` says only that the client has matched the
server's endpoints. On two busy cores the server's side once came more than 100 ms later
(a test's first ``get_state`` of the driver went unanswered in 10 s).

What proves the server's side: a participant takes another's endpoint announcements in the order
they were made (the discovery traffic is reliable and in order), so once the server's process
has sent data to a reader created *after* the client, it has also matched the client's reply
reader. A server that publishes steadily (a driver's joint states) proves it with its first
sample. One that may not publish yet proves it with its log: :class:`HeardNodes` reads
``/rosout``, which rcl keeps transient-local, and every fjm node logs ``ready`` at start-up.
Create the clients first, then the proving reader, and call once both hold.

The same order holds the other way: a request that arrived shows that the server has matched the
writers the client's process made before the client.
"""

from __future__ import annotations

from typing import Any

from fjm_control.ros.qos import ROSOUT_QOS


class HeardNodes:
    """The names of the nodes whose ``/rosout`` records have reached ``node`` (create it after the
    clients whose servers it is to vouch for)."""

    def __init__(self, node: Any) -> None:
        from rcl_interfaces.msg import Log

        self.names: set[str] = set()
        node.create_subscription(Log, "/rosout", self._on_log, ROSOUT_QOS)

    def _on_log(self, msg: Any) -> None:
        self.names.add(msg.name)

    def __contains__(self, name: str) -> bool:
        return name.lstrip("/").replace("/", ".") in self.names
