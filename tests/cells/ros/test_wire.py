"""The rmw_zenoh wire format against what ROS 2 itself writes: tokens, an attachment and a
CDR payload captured from ROS 2 Jazzy's demo nodes (rmw_zenoh_cpp 0.2.13, domain 87), the
tokens of rmw_zenoh's docs/design.md, and the RIHS01 hashes ROS publishes for its types."""

import numpy as np
import pytest

from cells.ros import messages, wire
from cells.types import Intrinsics, PointCloud

# captured from rmw_zenoh_cpp 0.2.13 (ROS 2 Jazzy): demo_nodes_cpp talker and listener,
# tf2_ros static_transform_publisher
TALKER_NODE = "@ros2_lv/87/78cf7f7f723020cd89f943acf3eb2710/0/0/NN/%/%/talker"
TALKER_CHATTER = ("@ros2_lv/87/78cf7f7f723020cd89f943acf3eb2710/0/11/MP/%/%/talker/%chatter/"
                  "std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db"
                  "1288021743503259e948f6b1a18/::,7:,:,:,,")
LISTENER_CHATTER = ("@ros2_lv/87/f54a4cdf922715d7d8be8d57bc314b9b/0/11/MS/%/%/listener/"
                    "%chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a7"
                    "0dfd4bd59db1288021743503259e948f6b1a18/::,10:,:,:,,")
STATIC_TF = ("@ros2_lv/87/35014fbe89d585c32f08f47d73e62323/0/11/MP/%/%/static_transform_"
             "publisher_QjRTOJWJVsBx8onc/%tf_static/tf2_msgs::msg::dds_::TFMessage_/RIHS01_"
             "e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087/:1:,1:,:,:,,")
CHATTER_KEY = ("87/chatter/std_msgs::msg::dds_::String_/"
               "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18")
CHATTER_ATTACHMENT = bytes.fromhex(
    "0300000000000000dca5f02d39ace8181031b1bb10e2fda68e3b7018e216540748")
CHATTER_PAYLOAD = bytes.fromhex("000100000f00000048656c6c6f20576f726c643a203300")
# rmw_zenoh docs/design.md, "Graph Cache"
DESIGN_LISTENER = "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
DESIGN_TALKER = ("@ros2_lv/0/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
                 "std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db12"
                 "88021743503259e948f6b1a18/::,7:,:,:,,")
# the hashes ROS 2 Jazzy's rosidl gives these types (its share/<pkg>/msg/<Type>.json)
ROS_HASHES = {
    messages.CLOUD: "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5",
    messages.IMAGE: "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47",
    messages.INFO: "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
    messages.TF: "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    messages.DETECTIONS:
        "RIHS01_793f5eab9595ac1c0da07873cc859db42eae51f0ee76056db8562515d830e018",
    messages.MARKERS:
        "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
    messages.OCTOMAP:
        "RIHS01_9891a19a05b70ec20aa8f45db3f8300b9ab80afff32c61c549d25087da9625b0",
    "std_msgs/msg/String":
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
}


@pytest.mark.parametrize("msgtype", sorted(ROS_HASHES))
def test_type_hashes_are_ros_own(msgtype):
    assert messages.type_hash(msgtype) == ROS_HASHES[msgtype]


def test_data_key_of_a_topic():
    key = wire.topic_key(87, "/chatter", "std_msgs/msg/String",
                         messages.type_hash("std_msgs/msg/String"))
    assert key == CHATTER_KEY
    assert wire.topic_key(0, "/camera/depth/points", messages.CLOUD, "H") == (
        "0/camera/depth/points/sensor_msgs::msg::dds_::PointCloud2_/H")


@pytest.mark.parametrize("token", [TALKER_NODE, TALKER_CHATTER, LISTENER_CHATTER, STATIC_TF,
                                   DESIGN_LISTENER, DESIGN_TALKER])
def test_tokens_of_ros_nodes_read_and_written_back(token):
    assert wire.parse_token(token).key() == token


def test_token_parts():
    t = wire.parse_token(STATIC_TF)
    assert (t.domain, t.kind, t.namespace, t.topic, t.msgtype) == (
        87, "MP", "/", "/tf_static", "tf2_msgs/msg/TFMessage")
    assert t.qos == wire.STATIC_QOS
    assert wire.parse_token(LISTENER_CHATTER).qos == wire.Qos(depth=10)
    assert wire.parse_token(TALKER_NODE).node == "talker"


def test_our_tokens_have_ros_layout():
    """A publisher of ours in a namespace, with the sensor-data QoS: every part where
    rmw_zenoh puts it, the namespace and topic mangled."""
    token = wire.Token(0, "ab12", 0, 3, "MP", "/robot", "graphkit", "/robot/labels",
                       messages.CLOUD, ROS_HASHES[messages.CLOUD], wire.SENSOR_QOS).key()
    assert token == ("@ros2_lv/0/ab12/0/3/MP/%/%robot/graphkit/%robot%labels/"
                     "sensor_msgs::msg::dds_::PointCloud2_/" + ROS_HASHES[messages.CLOUD]
                     + "/2::,5:,:,:,,")
    assert wire.parse_token(token).qos == wire.SENSOR_QOS


@pytest.mark.parametrize("bad", ["@ros2_lv/87/x", TALKER_CHATTER.replace("/MP/", "/XX/"),
                                 TALKER_CHATTER + "/extra/more",
                                 TALKER_CHATTER.replace("/0/11/", "/0/x/"),
                                 TALKER_CHATTER.replace(":,7:", ":7:")])
def test_malformed_tokens_are_refused(bad):
    with pytest.raises(wire.WireError):
        wire.parse_token(bad)


def test_qos_strings():
    assert wire.Qos(depth=7).key() == "::,7:,:,:,,"
    assert wire.STATIC_QOS.key() == ":1:,1:,:,:,,"
    assert wire.SENSOR_QOS.key() == "2::,5:,:,:,,"
    assert wire.RESULT_QOS.key() == "::,10:,:,:,,"
    assert wire.Qos(depth=42).key() == "::,:,:,:,,"


def test_attachment_of_a_talker_sample():
    att = wire.Attachment.decode(CHATTER_ATTACHMENT)
    assert att.sequence == 3 and att.stamp_ns > 1_700_000_000 * 10**9
    assert att.encode() == CHATTER_ATTACHMENT
    assert wire.gid(TALKER_CHATTER) == att.gid  # XXH3-128 of the publisher's token


@pytest.mark.parametrize("bad", [b"", None, CHATTER_ATTACHMENT[:-1],
                                 CHATTER_ATTACHMENT[:16] + b"\x0f" + CHATTER_ATTACHMENT[17:],
                                 b'{"seq": 1}'])
def test_malformed_attachments_are_refused(bad):
    with pytest.raises(wire.WireError):
        wire.Attachment.decode(bad)


def test_cdr_payload_of_a_talker_sample():
    msg = messages.deserialize(CHATTER_PAYLOAD, "std_msgs/msg/String")
    assert msg.data == "Hello World: 3"
    assert messages.serialize(msg, "std_msgs/msg/String") == CHATTER_PAYLOAD


def test_type_names():
    assert wire.dds_type(messages.DETECTIONS) == "vision_msgs::msg::dds_::Detection3DArray_"
    assert wire.ros_type("tf2_msgs::msg::dds_::TFMessage_") == messages.TF
    for bad in ("sensor_msgs/Image", "Image", "a/b/c/d"):
        with pytest.raises(wire.WireError):
            wire.dds_type(bad)


def test_topic_names_resolve_as_ros_resolves_them():
    assert wire.resolve_topic("labels", "/robot") == "/robot/labels"
    assert wire.resolve_topic("~/labels", "/robot", node="graphkit") == "/robot/graphkit/labels"
    assert wire.resolve_topic("/abs", "/robot") == "/abs"
    assert wire.resolve_topic("points", "/", {"points": "/camera/points"}) == "/camera/points"
    for bad in ("/a//b", "/3d/points", "/a b", ""):
        with pytest.raises(wire.WireError):
            wire.resolve_topic(bad)


DDS_NAMES = {
    messages.CLOUD: "sensor_msgs::msg::dds_::PointCloud2_",
    messages.IMAGE: "sensor_msgs::msg::dds_::Image_",
    messages.INFO: "sensor_msgs::msg::dds_::CameraInfo_",
    messages.TF: "tf2_msgs::msg::dds_::TFMessage_",
    messages.DETECTIONS: "vision_msgs::msg::dds_::Detection3DArray_",
    messages.MARKERS: "visualization_msgs::msg::dds_::MarkerArray_",
}


@pytest.mark.parametrize("msgtype", sorted(DDS_NAMES))
def test_keys_and_tokens_of_each_type_have_rmw_zenoh_layout(msgtype):
    """design.md: key ``<domain>/<fully_qualified_name>/<type_name>/<type_hash>``, token
    ``@ros2_lv/<domain>/<zid>/<nid>/<id>/<entity>/<enclave>/<namespace>/<node>/<topic>/
    <type>/<hash>/<qos>``, with the hash ROS gives the type."""
    h = messages.type_hash(msgtype)
    assert h == ROS_HASHES[msgtype]
    assert wire.topic_key(3, "/robot/x", msgtype, h) == f"3/robot/x/{DDS_NAMES[msgtype]}/{h}"
    token = wire.Token(3, "ff01", 0, 7, "MS", "/", "graphkit", "/robot/x", msgtype, h,
                       wire.SENSOR_QOS).key()
    assert token == (f"@ros2_lv/3/ff01/0/7/MS/%/%/graphkit/%robot%x/{DDS_NAMES[msgtype]}/"
                     f"{h}/2::,5:,:,:,,")
    back = wire.parse_token(token)
    assert (back.msgtype, back.type_hash, back.topic) == (msgtype, h, "/robot/x")


@pytest.mark.parametrize("msgtype", sorted(DDS_NAMES))
def test_each_type_survives_cdr(msgtype):
    """An empty-ish message of each type encodes and decodes to itself through rosbags'
    CDR, with the 4-byte little-endian encapsulation header ROS writes."""
    samples = {
        messages.CLOUD: lambda: messages.cloud_message(
            PointCloud(np.zeros((2, 2, 3), np.float32)), 5, "cam"),
        messages.IMAGE: lambda: messages.color_message(np.zeros((2, 2, 3), np.uint8), 5,
                                                       "cam"),
        messages.INFO: lambda: messages.camera_info_message(Intrinsics(4, 3, 2, 2, 1, 1), 5,
                                                            "cam"),
        messages.TF: lambda: messages.tf_message([messages.transform_message(
            np.eye(4), 5, "map", "cam")]),
        messages.DETECTIONS: lambda: messages.new(messages.DETECTIONS,
                                                  header=messages.header(5, "cam"),
                                                  detections=[]),
        messages.MARKERS: lambda: messages.new(messages.MARKERS, markers=[]),
    }
    data = messages.serialize(samples[msgtype](), msgtype)
    assert data[:4] == b"\x00\x01\x00\x00"
    again = messages.serialize(messages.deserialize(data, msgtype), msgtype)
    assert again == data
    if msgtype not in (messages.MARKERS, messages.TF):  # those two have no header
        assert messages.cdr_stamp(data) == 5
