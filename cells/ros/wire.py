"""The ``rmw_zenoh`` wire format, as ROS 2 Jazzy's ``rmw_zenoh_cpp`` (0.2.x) writes it.

From ros2/rmw_zenoh ``docs/design.md``, ``liveliness_utils.cpp`` and
``attachment_helpers.cpp``:

- data key expression ``<domain>/<topic without its leading slash>/<DDS type>/<type hash>``,
  e.g. ``0/camera/points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_9198…``;
- liveliness token ``@ros2_lv/<domain>/<zid>/<nid>/<eid>/<NN|MP|MS>/<enclave>/<namespace>/
  <node>[/<topic>/<DDS type>/<type hash>/<qos>]``, every ``/`` inside a part replaced by
  ``%`` (an empty part is ``%``);
- QoS part ``<reliability>:<durability>:<history>,<depth>:<deadline>:<lifespan>:<liveliness>``
  with a component left empty when it is rmw_zenoh's default (reliable, volatile,
  keep-last, depth 42, infinite durations, automatic liveliness);
- attachment of every sample: int64 sequence number (from 1), int64 source timestamp (ns
  since the epoch), the publisher's 16-byte GID, serialized by zenoh-ext (33 bytes);
- GID: XXH3-128 of the entity's liveliness token, low 64 bits then high, little-endian.

zenoh-bridge-ros2dds (eclipse-zenoh/zenoh-plugin-ros2dds), which links DDS-based ROS 2
systems to Zenoh, uses other keys: the topic name alone (:func:`bridge_key`), CDR
payloads without attachments. rmw_zenoh and the bridge do not interoperate; a node
speaks one or the other (``NodeSettings.flavour``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from cells.errors import DataError

ADMIN_SPACE = "@ros2_lv"
KINDS = ("NN", "MP", "MS")
RELIABLE, BEST_EFFORT = 1, 2  # rmw_qos_reliability_policy_e
VOLATILE, TRANSIENT_LOCAL = 2, 1  # rmw_qos_durability_policy_e
DEFAULT_DEPTH = 42  # rmw_zenoh's default history depth
_NAME = re.compile(r"^[A-Za-z_~][A-Za-z0-9_~]*$")


class WireError(DataError):
    """A key expression, token or attachment not in rmw_zenoh's format."""


@dataclass(frozen=True)
class Qos:
    """The QoS graphkit offers: reliability, durability and a keep-last depth."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    depth: int = 10

    def key(self) -> str:
        """The token's QoS part, defaults left empty as rmw_zenoh writes them."""
        rel = "" if self.reliability == RELIABLE else str(self.reliability)
        dur = "" if self.durability == VOLATILE else str(self.durability)
        depth = "" if self.depth == DEFAULT_DEPTH else str(self.depth)
        return f"{rel}:{dur}:,{depth}:,:,:,,"

    @classmethod
    def parse(cls, text: str) -> Qos:
        parts = text.split(":")
        if len(parts) != 6 or "," not in parts[2]:
            raise WireError(f"QoS part '{text}' is not rmw_zenoh's six ':'-separated parts")
        _history, _, depth = parts[2].partition(",")
        try:
            return cls(int(parts[0] or RELIABLE), int(parts[1] or VOLATILE),
                       int(depth or DEFAULT_DEPTH))
        except ValueError:
            raise WireError(f"QoS part '{text}' holds a non-number") from None

    @property
    def reliable(self) -> bool:
        return self.reliability != BEST_EFFORT


SENSOR_QOS = Qos(BEST_EFFORT, VOLATILE, 5)  # rclcpp's SensorDataQoS
RESULT_QOS = Qos(RELIABLE, VOLATILE, 10)
STATIC_QOS = Qos(RELIABLE, TRANSIENT_LOCAL, 1)  # /tf_static


def dds_type(msgtype: str) -> str:
    """``sensor_msgs/msg/Image`` → ``sensor_msgs::msg::dds_::Image_``."""
    pkg, kind, name = _split_type(msgtype)
    return f"{pkg}::{kind}::dds_::{name}_"


def ros_type(dds: str) -> str:
    """``sensor_msgs::msg::dds_::Image_`` → ``sensor_msgs/msg/Image``."""
    m = re.fullmatch(r"(\w+)::(msg|srv)::dds_::(\w+)_", dds)
    if m is None:
        raise WireError(f"'{dds}' is not a ROS 2 DDS type name")
    return f"{m[1]}/{m[2]}/{m[3]}"


def _split_type(msgtype: str) -> tuple[str, str, str]:
    parts = msgtype.split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv") or not all(parts):
        raise WireError(f"'{msgtype}' is not a ROS 2 type name like sensor_msgs/msg/Image")
    return parts[0], parts[1], parts[2]


def resolve_topic(name: str, namespace: str = "/", remap: dict[str, str] | None = None,
                  node: str = "") -> str:
    """The fully qualified name of topic ``name``: remapped first (by its given or its
    resolved name), a relative name put under ``namespace``, ``~`` under the node."""
    remap = remap or {}
    name = remap.get(name, name)
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    if name.startswith("~"):
        name = f"{ns}/{node}{name[1:]}"
    elif not name.startswith("/"):
        name = f"{ns}/{name}"
    name = remap.get(name, name)
    check_topic(name)
    return name


def check_topic(name: str) -> None:
    """Raise WireError unless ``name`` is a valid fully qualified ROS 2 topic name."""
    tokens = name[1:].split("/") if name.startswith("/") else []
    if not tokens or not all(_NAME.match(t) and not t[0].isdigit() and "~" not in t
                             for t in tokens):
        raise WireError(f"'{name}' is not a valid ROS 2 topic name (absolute, parts of "
                        "letters, digits and '_', not starting with a digit)")


def check_name(name: str) -> str:
    """A topic name as a param gives it (absolute, relative or ``~/``-private), returned
    when valid; ValueError (for pydantic) naming the rule when not."""
    try:
        resolve_topic(name, "/", node="node")
    except WireError as err:
        raise ValueError(str(err)) from None
    return name


def topic_key(domain: int, topic: str, msgtype: str, hash_: str) -> str:
    """The data key expression of ``topic`` (fully qualified) for one type and hash."""
    return f"{domain}/{topic.strip('/')}/{dds_type(msgtype)}/{hash_}"


def bridge_key(topic: str) -> str:
    """The key zenoh-bridge-ros2dds gives a DDS topic (``ros2_name_to_key_expr``): the
    fully qualified name without its leading slash (the bridge's own namespace, when it
    is given one, comes first: remap the topic to match)."""
    return topic.strip("/")


def mangle(part: str) -> str:
    return part.replace("/", "%") if part else "%"


def demangle(part: str) -> str:
    return part.replace("%", "/")


@dataclass(frozen=True)
class Token:
    """A liveliness token's parts (topic fields empty for a node)."""

    domain: int
    zid: str
    nid: int
    eid: int
    kind: str
    namespace: str
    node: str
    topic: str = ""
    msgtype: str = ""
    type_hash: str = ""
    qos: Qos | None = None
    enclave: str = ""

    def key(self) -> str:
        parts = [ADMIN_SPACE, str(self.domain), self.zid, str(self.nid), str(self.eid),
                 self.kind, mangle(self.enclave), mangle(self.namespace), mangle(self.node)]
        if self.kind != "NN":
            parts += [mangle(self.topic), dds_type(self.msgtype), self.type_hash,
                      (self.qos or Qos()).key()]
        return "/".join(parts)


def parse_token(key: str) -> Token:
    """The parts of a liveliness token; WireError when it is not one of rmw_zenoh's."""
    parts = key.split("/")
    if len(parts) < 9 or parts[0] != ADMIN_SPACE or not all(parts):
        raise WireError(f"'{key}' is not an rmw_zenoh liveliness token")
    kind = parts[5]
    if kind not in ("NN", "MP", "MS", "SS", "SC"):
        raise WireError(f"'{key}': unknown entity kind '{kind}'")
    expected = 9 if kind == "NN" else 13
    if len(parts) not in (expected, expected + 1) or (len(parts) == 14 and kind == "NN"):
        raise WireError(f"'{key}': {len(parts)} parts; an {kind} token has {expected}")
    try:
        domain, nid, eid = int(parts[1]), int(parts[3]), int(parts[4])
    except ValueError:
        raise WireError(f"'{key}': domain and entity ids must be numbers") from None
    ns, node = demangle(parts[7]), demangle(parts[8])
    if kind == "NN":
        return Token(domain, parts[2], nid, eid, kind, ns, node,
                     enclave=demangle(parts[6]).strip("/") if parts[6] != "%" else "")
    return Token(domain, parts[2], nid, eid, kind, ns, node, demangle(parts[9]),
                 ros_type(parts[10]), parts[11], Qos.parse(parts[12]),
                 enclave=demangle(parts[6]).strip("/") if parts[6] != "%" else "")


def gid(token_key: str) -> bytes:
    """The 16-byte GID rmw_zenoh gives the entity of ``token_key``."""
    import xxhash
    v = xxhash.xxh3_128_intdigest(token_key.encode())
    return (v & (2**64 - 1)).to_bytes(8, "little") + (v >> 64).to_bytes(8, "little")


@dataclass(frozen=True)
class Attachment:
    """What rmw_zenoh attaches to every sample."""

    sequence: int
    stamp_ns: int
    gid: bytes

    def encode(self) -> bytes:
        from zenoh.ext import Int64, z_serialize
        if len(self.gid) != 16:
            raise WireError(f"a GID has 16 bytes; got {len(self.gid)}")
        return z_serialize((Int64(self.sequence), Int64(self.stamp_ns), self.gid)
                           ).to_bytes()

    @classmethod
    def decode(cls, data: bytes | None) -> Attachment:
        if not data:
            raise WireError("sample without an rmw_zenoh attachment")
        if len(data) != 33 or data[16] != 16:
            raise WireError(f"attachment of {len(data)} bytes is not rmw_zenoh's 33 "
                            "(sequence, timestamp, 16-byte GID)")
        return cls(int.from_bytes(data[:8], "little", signed=True),
                   int.from_bytes(data[8:16], "little", signed=True), bytes(data[17:]))
