"""A ROS 2 participant over Zenoh, as ``rmw_zenoh_cpp`` makes one: a Zenoh session, a node
liveliness token, publishers and subscriptions with their tokens, attachments on every
sample. The cells of one process that name the same node share it.

No ROS install is needed: messages are CDR through ``rosbags`` (``cells.ros.messages``),
keys and tokens follow ``cells.ros.wire``.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from cells.buffers import DropOldest
from cells.errors import DataError, DeviceError
from cells.ros import messages, wire

log = logging.getLogger("graphkit.ros2")
DEFAULT_CONNECT = ("tcp/localhost:7447",)  # rmw_zenoh's router
DEFAULT_LISTEN = ("tcp/localhost:0",)


@dataclass(frozen=True)
class NodeSettings:
    """Which ROS 2 node a cell belongs to and how its Zenoh session is configured."""

    node: str = "graphkit"
    namespace: str = "/"
    domain: int = 0
    connect: tuple[str, ...] = DEFAULT_CONNECT
    listen: tuple[str, ...] = DEFAULT_LISTEN
    config: str | None = None  # a Zenoh JSON5 config file instead of connect/listen
    flavour: str = "rmw_zenoh"  # or "bridge": zenoh-bridge-ros2dds's keys

    def zenoh_config(self) -> Any:
        """The session's config: the given file (or ``$ZENOH_SESSION_CONFIG_URI``), else
        rmw_zenoh's defaults (peer, no multicast, connect/listen); then
        ``$ZENOH_CONFIG_OVERRIDE`` on top, as rmw_zenoh applies it."""
        import zenoh
        path = self.config or os.environ.get("ZENOH_SESSION_CONFIG_URI")
        if path:
            try:
                cfg = zenoh.Config.from_file(path)
            except Exception as err:
                raise DataError(f"Zenoh config '{path}': {err}") from err
        else:
            cfg = zenoh.Config()
            cfg.insert_json5("mode", '"peer"')
            cfg.insert_json5("scouting/multicast/enabled", "false")
            cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
            cfg.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        _override(cfg, os.environ.get("ZENOH_CONFIG_OVERRIDE", ""))
        return cfg


def _override(cfg: Any, text: str) -> None:
    """Apply rmw_zenoh's ``ZENOH_CONFIG_OVERRIDE``: ``key=json5;key=json5``, e.g.
    ``connect/endpoints=["tcp/192.168.1.2:7447"];mode="client"``."""
    for item in filter(None, (t.strip() for t in text.split(";"))):
        key, eq, value = item.partition("=")
        if not eq:
            raise DataError(f"ZENOH_CONFIG_OVERRIDE: '{item}' is not key=value")
        try:
            cfg.insert_json5(key.strip(), value.strip())
        except Exception as err:
            raise DataError(f"ZENOH_CONFIG_OVERRIDE: '{item}': {err}") from err


@dataclass
class Problems:
    """Counts of bad input by kind, with the first message of each; thread-safe. The
    first of a kind is logged at once; cells report the counts as warnings."""

    counts: dict[str, int] = field(default_factory=dict)
    first: dict[str, str] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _reported: dict[str, int] = field(default_factory=dict)

    def add(self, kind: str, message: str) -> None:
        with self._lock:
            n = self.counts.get(kind, 0)
            self.counts[kind] = n + 1
            if n == 0:
                self.first[kind] = message
        if n == 0:
            log.warning("%s (further ones are counted)", message)

    def new_since_last(self) -> list[tuple[str, int]]:
        """(first message of the kind, how many new) for kinds seen since the last call."""
        out = []
        with self._lock:
            for kind, n in self.counts.items():
                seen = self._reported.get(kind, 0)
                if n > seen:
                    out.append((self.first[kind], n - seen))
                    self._reported[kind] = n
        return out


class Received:
    """One sample as it arrived: its key, attachment and arrival time (wall clock ns),
    and its CDR payload, copied out of Zenoh's buffer only when first read (a frame
    dropped unread is never copied)."""

    __slots__ = ("_bytes", "_raw", "arrived_ns", "attachment", "key")

    def __init__(self, key: str, raw: Any, attachment: wire.Attachment, arrived_ns: int):
        self.key, self._raw, self.attachment, self.arrived_ns = key, raw, attachment, arrived_ns
        self._bytes: bytes | None = None

    @property
    def payload(self) -> bytes:
        if self._bytes is None:
            raw, self._raw = self._raw, None
            self._bytes = raw if isinstance(raw, bytes) else raw.to_bytes()
        return self._bytes


def _undeclare(topic: str, *handles: Any) -> None:
    """Undeclare Zenoh entities (tokens, publishers, subscribers) of ``topic``; a closed
    session's are gone already, which is no error."""
    for handle in handles:
        try:
            if handle is not None:
                handle.undeclare()
        except Exception as err:  # the session may be closed already
            log.debug("undeclare %s: %s", topic, err)


class Publisher:
    """Publishes one topic: CDR payload, rmw_zenoh attachment, an ``MP`` token.

    Reliable topics block briefly when Zenoh's queue is full (a large labelled cloud is
    not lost to a busy moment); best-effort ones drop, as a sensor's do."""

    def __init__(self, node: Participant, topic: str, msgtype: str, qos: wire.Qos,
                 block: bool | None = None):
        import zenoh
        self.topic, self.msgtype = topic, msgtype
        h = messages.type_hash(msgtype)
        bridge = node.settings.flavour == "bridge"
        self.key = (wire.bridge_key(topic) if bridge
                    else wire.topic_key(node.settings.domain, topic, msgtype, h))
        self.token = node.token("MP", topic, msgtype, qos)
        self.gid = wire.gid(self.token)
        self._sequence = 0
        self.last_sent_ns = 0  # the attachment stamp of the last sample sent
        self._lock = threading.Lock()
        self._pub = node.session.declare_publisher(
            self.key, reliability=(zenoh.Reliability.RELIABLE if qos.reliable
                                   else zenoh.Reliability.BEST_EFFORT),
            congestion_control=(zenoh.CongestionControl.BLOCK
                                if (qos.reliable if block is None else block)
                                else zenoh.CongestionControl.DROP))
        self._live = (None if bridge
                      else node.session.liveliness().declare_token(self.token))

    def wait_for_subscribers(self, timeout: float = 5.0) -> bool:
        """Wait until a subscriber matches this publisher's key (Zenoh's matching
        status); False when none did within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self._pub.matching_status.matching:
                return True
            time.sleep(0.01)
        return False

    def publish(self, msg: Any, stamp_ns: int | None = None) -> bytes:
        """Serialize and send ``msg``; returns the CDR bytes sent."""
        return self.publish_cdr(messages.serialize(msg, self.msgtype), stamp_ns)

    def publish_cdr(self, payload: bytes, stamp_ns: int | None = None) -> bytes:
        with self._lock:
            self._sequence += 1
            seq = self._sequence
        att = wire.Attachment(seq, time.time_ns() if stamp_ns is None else stamp_ns,
                              self.gid)
        self.last_sent_ns = att.stamp_ns
        self._pub.put(payload, attachment=att.encode())
        return payload

    def close(self) -> None:
        _undeclare(self.topic, self._live, self._pub)


class Subscription:
    """Receives one topic into a drop-oldest buffer; an ``MS`` token says it listens.

    It listens under the topic for every type and hash, so a publisher of another type or
    type version is reported (once per kind, counted) instead of silently missed. Samples
    without rmw_zenoh's attachment are dropped, as rmw_zenoh drops them.

    Through zenoh-bridge-ros2dds (``flavour`` "bridge") the key is the topic name alone:
    the type cannot be checked, and samples come without attachments."""

    def __init__(self, node: Participant, topic: str, msgtype: str, qos: wire.Qos,
                 depth: int, history: bool = False,
                 on_sample: Callable[[Received], None] | None = None):
        self.topic, self.msgtype = topic, msgtype
        self.node = node
        self.hash = messages.type_hash(msgtype)
        self.dds = wire.dds_type(msgtype)
        self.bridge = node.settings.flavour == "bridge"
        self.prefix = f"{node.settings.domain}/{topic.strip('/')}/"
        self.token = node.token("MS", topic, msgtype, qos)
        self.buffer = DropOldest(depth)
        self._on_sample = on_sample or self.buffer.put
        self.lost = 0  # samples missing from publishers' sequences (lost in transport)
        self._last_sequence: dict[bytes, int] = {}
        key = wire.bridge_key(topic) if self.bridge else self.prefix + "**"
        if history:  # transient local: ask late-joining publishers' caches too
            from zenoh.ext import HistoryConfig, declare_advanced_subscriber
            self._sub = declare_advanced_subscriber(
                node.session, key, self._receive,
                history=HistoryConfig(detect_late_publishers=True))
        else:
            self._sub = node.session.declare_subscriber(
                key, self._receive_bridged if self.bridge else self._receive)
        self._live = (None if self.bridge
                      else node.session.liveliness().declare_token(self.token))

    def _receive_bridged(self, sample: Any) -> None:
        now = time.time_ns()
        raw = sample.attachment.to_bytes() if sample.attachment is not None else None
        try:
            att = wire.Attachment.decode(raw)
        except wire.WireError:
            att = wire.Attachment(0, now, bytes(16))  # the bridge sends none
        self._on_sample(Received(str(sample.key_expr), sample.payload, att, now))

    def _receive(self, sample: Any) -> None:
        try:
            key = str(sample.key_expr)
            rest = key[len(self.prefix):].split("/")
            if len(rest) != 2:
                return  # a topic below this one
            dds, hash_ = rest
            if dds != self.dds:
                self.node.problems.add(
                    f"type:{self.topic}", f"{self.topic}: a publisher sends {dds}, not "
                    f"{self.msgtype}; its samples are skipped")
                return
            if hash_ != self.hash:
                self.node.problems.add(
                    f"hash:{self.topic}", f"{self.topic}: type hash mismatch ({hash_} is "
                    f"not {self.msgtype}'s {self.hash}): the publisher's definition "
                    "differs; its samples are skipped")
                return
            raw = sample.attachment.to_bytes() if sample.attachment is not None else None
            try:
                att = wire.Attachment.decode(raw)
            except wire.WireError as err:
                self.node.problems.add(f"attachment:{self.topic}",
                                       f"{self.topic}: {err}; sample skipped")
                return
            self._count_lost(att)
            self._on_sample(Received(key, sample.payload, att, time.time_ns()))
        except Exception as err:  # never let a bad sample kill zenoh's thread
            self.node.problems.add(f"receive:{self.topic}",
                                   f"{self.topic}: sample skipped ({type(err).__name__}: "
                                   f"{err})")

    def _count_lost(self, att: wire.Attachment) -> None:
        """Gaps in a publisher's sequence numbers are samples lost on the way (best
        effort over a busy link), as rmw_zenoh counts them for MESSAGE_LOST; a sequence
        that goes back is a publisher that restarted."""
        last = self._last_sequence.get(att.gid)
        if last is not None and att.sequence > last + 1:
            self.lost += att.sequence - last - 1
        self._last_sequence[att.gid] = att.sequence

    def close(self) -> None:
        _undeclare(self.topic, self._live, self._sub)


class Participant:
    """One ROS 2 node on one Zenoh session (``rmw_zenoh``'s context and node)."""

    def __init__(self, settings: NodeSettings):
        import zenoh
        self.settings = settings
        try:
            self.session = zenoh.open(settings.zenoh_config())
        except DataError:
            raise
        except Exception as err:
            raise DeviceError(f"cannot open a Zenoh session ({err}); check the "
                              "'connect'/'listen' endpoints") from err
        self.zid = str(self.session.zid())
        self._next_id = 0
        self._lock = threading.Lock()
        self.problems = Problems()
        self.node_id = self._take_id()
        self.node_token = wire.Token(settings.domain, self.zid, self.node_id, self.node_id,
                                     "NN", settings.namespace, settings.node).key()
        self._node_live = self.session.liveliness().declare_token(self.node_token)
        self.users = 0

    def _take_id(self) -> int:
        with self._lock:
            i = self._next_id
            self._next_id += 1
            return i

    def token(self, kind: str, topic: str, msgtype: str, qos: wire.Qos) -> str:
        s = self.settings
        return wire.Token(s.domain, self.zid, self.node_id, self._take_id(), kind,
                          s.namespace, s.node, topic, msgtype, messages.type_hash(msgtype),
                          qos).key()

    def topic(self, name: str, remap: dict[str, str] | None = None) -> str:
        return wire.resolve_topic(name, self.settings.namespace, remap, self.settings.node)

    def close(self) -> None:
        try:
            self._node_live.undeclare()
        finally:
            self.session.close()


_NODES: dict[NodeSettings, Participant] = {}
_NODES_LOCK = threading.Lock()


def acquire(settings: NodeSettings) -> Participant:
    """The process's participant for ``settings``, opened on first use."""
    with _NODES_LOCK:
        node = _NODES.get(settings)
        if node is None:
            node = _NODES[settings] = Participant(settings)
        node.users += 1
        return node


def release(node: Participant) -> None:
    """Give back a participant; the last user closes it."""
    with _NODES_LOCK:
        node.users -= 1
        if node.users <= 0:
            _NODES.pop(node.settings, None)
            node.close()
