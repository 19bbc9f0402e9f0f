"""A participant as a ROS 2 system sees it: its node, publisher and subscription tokens
in rmw_zenoh's layout, attachments numbered from 1 with the publisher's GID, tokens gone
when it closes."""

import time
from contextlib import contextmanager

import pytest

from cells.errors import DataError
from cells.ros import messages, wire
from cells.ros.node import NodeSettings, Publisher, Subscription, _override, acquire, release


def _tokens(session, domain=0):
    out = []
    for reply in session.liveliness().get(f"@ros2_lv/{domain}/**", timeout=2.0):
        if reply.ok is not None:
            out.append(wire.parse_token(str(reply.ok.key_expr)))
    return out


@contextmanager
def _chatter(camera_settings, endpoint):
    """A node publishing std_msgs/String on /chatter and a listener subscribed to it (a
    buffer of 10): (node, subscription, publisher); both nodes released after."""
    node = acquire(camera_settings)
    listener = acquire(NodeSettings("listener", "/", 0, (endpoint,), ()))
    try:
        sub = Subscription(listener, "/chatter", "std_msgs/msg/String", wire.RESULT_QOS, 10)
        pub = Publisher(node, "/chatter", "std_msgs/msg/String", wire.RESULT_QOS)
        yield node, sub, pub
    finally:
        release(listener)
        release(node)


def test_a_ros2_system_lists_the_node_and_its_topics(camera_settings, endpoint):
    watcher = acquire(camera_settings)  # stands for `ros2 node list` / `ros2 topic list`
    node = acquire(NodeSettings("graphkit", "/robot", 0, (endpoint,), ()))
    try:
        pub = Publisher(node, node.topic("~/labels"), messages.CLOUD, wire.RESULT_QOS)
        sub = Subscription(node, node.topic("points"), messages.CLOUD, wire.SENSOR_QOS, 1)
        time.sleep(0.3)
        mine = [t for t in _tokens(watcher.session) if t.zid == node.zid]
        kinds = {t.kind: t for t in mine}
        assert set(kinds) == {"NN", "MP", "MS"}
        assert (kinds["NN"].namespace, kinds["NN"].node) == ("/robot", "graphkit")
        p = kinds["MP"]
        assert (p.topic, p.msgtype, p.type_hash, p.qos) == (
            "/robot/graphkit/labels", messages.CLOUD, messages.type_hash(messages.CLOUD),
            wire.RESULT_QOS)
        assert (kinds["MS"].topic, kinds["MS"].qos) == ("/robot/points", wire.SENSOR_QOS)
        assert len({t.eid for t in mine}) == 3  # one entity id each
        pub.close()
        sub.close()
    finally:
        release(node)
    time.sleep(0.3)
    assert not [t for t in _tokens(watcher.session) if t.zid == node.zid]
    release(watcher)


def test_samples_carry_rmw_zenoh_attachments(camera_settings, endpoint):
    with _chatter(camera_settings, endpoint) as (_, sub, pub):
        assert pub.key == ("0/chatter/std_msgs::msg::dds_::String_/"
                           + messages.type_hash("std_msgs/msg/String"))
        assert pub.wait_for_subscribers()
        before = time.time_ns()
        for i in range(3):
            pub.publish(messages.new("std_msgs/msg/String", data=f"hello {i}"))
        got = [sub.buffer.get(2.0) for _ in range(3)]
    assert [g.attachment.sequence for g in got] == [1, 2, 3]
    assert all(g.attachment.gid == wire.gid(pub.token) for g in got)
    assert all(before <= g.attachment.stamp_ns <= time.time_ns() for g in got)
    assert [messages.deserialize(g.payload, "std_msgs/msg/String").data for g in got] == [
        "hello 0", "hello 1", "hello 2"]


def test_cells_with_equal_settings_share_one_node(camera_settings):
    a, b = acquire(camera_settings), acquire(camera_settings)
    try:
        assert a is b and a.users == 2
    finally:
        release(a)
        release(b)


def test_config_override_as_rmw_zenoh_reads_it():
    import zenoh
    cfg = zenoh.Config()
    _override(cfg, 'mode="client";connect/endpoints=["tcp/10.0.0.1:7447"]')
    assert cfg.get_json("mode") == '"client"'
    with pytest.raises(DataError, match="not key=value"):
        _override(cfg, "mode")
    with pytest.raises(DataError, match="ZENOH_CONFIG_OVERRIDE"):
        _override(cfg, "no/such/key=1")


def test_through_zenoh_bridge_ros2dds_keys_are_topic_names(camera_settings, endpoint):
    """A DDS system behind zenoh-bridge-ros2dds: the bridge puts CDR on the topic's name
    (no attachment, no type in the key); our publisher answers on its topic's name."""
    bridge = acquire(camera_settings)  # stands for the bridge
    node = acquire(NodeSettings("graphkit", "/", 0, (endpoint,), (), flavour="bridge"))
    try:
        sub = Subscription(node, "/camera/depth/points", "std_msgs/msg/String",
                           wire.SENSOR_QOS, 4)
        pub = Publisher(node, "/graphkit/labels", "std_msgs/msg/String", wire.RESULT_QOS)
        assert pub.key == "graphkit/labels"
        seen = []
        listener = bridge.session.declare_subscriber("graphkit/labels", seen.append)
        time.sleep(0.3)
        bridge.session.put("camera/depth/points", messages.serialize(
            messages.new("std_msgs/msg/String", data="from dds"), "std_msgs/msg/String"))
        got = sub.buffer.get(2.0)
        pub.publish(messages.new("std_msgs/msg/String", data="to dds"))
        time.sleep(0.3)
        listener.undeclare()
    finally:
        release(node)
        release(bridge)
    assert messages.deserialize(got.payload, "std_msgs/msg/String").data == "from dds"
    assert len(seen) == 1


def test_gaps_in_a_publisher_s_sequence_are_counted_as_lost(camera_settings, endpoint):
    with _chatter(camera_settings, endpoint) as (node, sub, pub):
        assert pub.wait_for_subscribers()
        payload = messages.serialize(messages.new("std_msgs/msg/String", data="x"),
                                     "std_msgs/msg/String")
        warm = bytes(16)  # another publisher's GID: the route is up once one arrives
        for _ in range(50):
            if sub.buffer.received:
                break
            node.session.put(pub.key, payload, attachment=wire.Attachment(
                sub.buffer.received + 1, 1, warm).encode())
            time.sleep(0.2)
        before = sub.buffer.received
        for seq in (1, 2, 5, 6, 1):  # 3 and 4 lost; then the publisher restarted
            node.session.put(pub.key, payload,
                             attachment=wire.Attachment(seq, 1, pub.gid).encode())
        deadline = time.monotonic() + 5
        while sub.buffer.received < before + 5 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert sub.buffer.received == before + 5 and sub.lost == 2
