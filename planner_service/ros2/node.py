"""A ROS 2 node over a zenoh session: publishers, subscriptions and service servers that speak
CDR, in either convention of wire.py. Each part of the project only says "publish this Path on
/plan"; this module writes the keys, attachments and liveliness tokens.

Bad input never reaches a callback: a sample that does not decode, or carries the wrong type
hash or no attachment (rmw_zenoh), is logged once per topic and reason, and dropped.
"""

from __future__ import annotations

import itertools
import logging
import threading
from collections.abc import Callable

import zenoh
import zenoh.ext

from planner_service.ros2.messages import NO_HASH, types_for
from planner_service.ros2.wire import Gid, Wire, endpoint_token, node_token, parse_attachment, qos_chunk

log = logging.getLogger("planner_service.ros2")
BRIDGE_QOS = ":::"  # what the bridge's own tokens carry for a default (volatile, reliable) topic
_NODE_IDS = itertools.count(1)
TRANSIENT_HISTORY = 1
# As rmw_zenoh sets a reliable transient-local topic up (rmw_publisher_data.cpp,
# rmw_subscription_data.cpp): the publisher sends a heartbeat after each sample, this often at
# most, and a subscriber that hears of a sample it missed (a large /map dropped by a congested
# link) fetches it from the publisher's cache. Without it such a map was lost for good whenever
# the subscriber had already asked that cache before the sample was put (a CI run saw this).
MISS_HEARTBEAT = 0.5  # [s]: rmw_zenoh's SAMPLE_MISS_DETECTION_HEARTBEAT_PERIOD (500 ms)


class Node:
    def __init__(self, session: zenoh.Session, wire: Wire, name: str):
        self.session, self.wire, self.name = session, wire, name
        self.zid = str(session.info.zid())
        self.types = types_for(wire.distro)  # its messages: Nav2's differ between distributions
        self.node_id = next(_NODE_IDS)
        self._entity_ids = itertools.count(self.node_id * 100 + 1)
        self._declared: list = []
        self._warned: set[tuple[str, str]] = set()
        self._lock = threading.Lock()
        if wire.mode == "rmw_zenoh":
            self._token(node_token(wire, self.zid, self.node_id, name))

    def _token(self, key: str) -> None:
        self._declared.append(self.session.liveliness().declare_token(key))

    def _announce(self, kind: str, ros_name: str, typename: str, transient_local: bool = False) -> None:
        if self.wire.mode == "bridge" and kind != "publisher":
            return  # the bridge reads a topic while a zenoh subscriber exists; it needs no token
        qos = BRIDGE_QOS if self.wire.mode == "bridge" else qos_chunk(1 if transient_local else 10, transient_local)
        self._token(endpoint_token(self.wire, self.zid, self.node_id, next(self._entity_ids), kind, self.name,
                                   ros_name, typename, qos))

    def warn_once(self, topic: str, reason: str) -> None:
        """Log a bad sample's reason the first time it is seen on this topic."""
        with self._lock:
            if (topic, reason) in self._warned:
                return
            self._warned.add((topic, reason))
        log.warning("%s: %s; ignored (logged once)", topic, reason)

    def publisher(self, ros_name: str, typename: str, transient_local: bool = False) -> Publisher:
        key = self.wire.key(ros_name, typename)
        if transient_local:  # late subscribers get the last sample (a map)
            raw = zenoh.ext.declare_advanced_publisher(
                self.session, key, cache=zenoh.ext.CacheConfig(max_samples=TRANSIENT_HISTORY),
                sample_miss_detection=zenoh.ext.MissDetectionConfig(sporadic_heartbeat=MISS_HEARTBEAT),
                publisher_detection=True)
        else:
            raw = self.session.declare_publisher(key)
        self._declared.append(raw)
        self._announce("publisher", ros_name, typename, transient_local)
        return Publisher(raw, typename, Gid() if self.wire.mode == "rmw_zenoh" else None, self.types)

    def subscribe(self, ros_name: str, typename: str, callback: Callable, transient_local: bool = False,
                  read: Callable[[bytes], object] | None = None) -> None:
        """``callback(message)`` for each good sample (on zenoh's thread: keep it short). ``read``,
        if given, reads the CDR in place of the generic decoder (None: it cannot, decode it)."""
        topic = self.wire.name(ros_name)
        expected = self.types.type_hash(typename)

        def on_sample(sample: zenoh.Sample) -> None:
            message = self._accept(topic, typename, expected, str(sample.key_expr), sample.payload.to_bytes(),
                                   sample.attachment, read)
            if message is not None:
                try:
                    callback(message)
                except Exception:  # noqa: BLE001 - one bad message must not stop the subscription
                    log.exception("%s: handling a %s failed", topic, typename)

        key = self.wire.key_any_hash(ros_name, typename)
        if transient_local:
            sub = zenoh.ext.declare_advanced_subscriber(
                self.session, key, on_sample,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
                recovery=zenoh.ext.RecoveryConfig(heartbeat=True), subscriber_detection=True)
        else:
            sub = self.session.declare_subscriber(key, on_sample)
        self._declared.append(sub)
        self._announce("subscriber", ros_name, typename, transient_local)

    def _accept(self, topic: str, typename: str, expected_hash: str, key: str, payload: bytes, attachment,
                read: Callable[[bytes], object] | None = None):
        if self.wire.mode == "rmw_zenoh":
            got = self.wire.hash_in(key)
            if got not in (expected_hash, NO_HASH):
                self.warn_once(topic, f"a sample of type hash {got} where {typename} is {expected_hash}")
                return None
            if parse_attachment(attachment.to_bytes() if attachment is not None else None) is None:
                self.warn_once(topic, "a sample without rmw_zenoh's 33-byte attachment")
                return None
        try:
            message = read(payload) if read is not None else None
            return message if message is not None else self.types.decode(payload, typename)
        except ValueError as e:
            self.warn_once(topic, str(e))
            return None

    def serve(self, ros_name: str, srvtype: str, handler: Callable) -> None:
        """A service: ``handler(request, reply)`` for each good request; ``reply(response)`` answers
        it, from any thread (``response``: a message, or its CDR bytes already written)."""
        service = self.wire.name(ros_name)
        request_type, response_type = f"{srvtype}_Request", f"{srvtype}_Response"

        def on_query(query: zenoh.Query) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            try:
                request = self.types.decode(payload, request_type)
            except ValueError as e:
                self.warn_once(service, str(e))
                with query:
                    query.reply_err(str(e).encode())
                return
            attachment = query.attachment.to_bytes() if query.attachment is not None else None
            if self.wire.mode == "rmw_zenoh" and parse_attachment(attachment) is None:
                self.warn_once(service, "a request without rmw_zenoh's 33-byte attachment")
                with query:
                    query.reply_err(b"missing rmw_zenoh attachment")
                return

            def reply(response) -> None:  # the client matches the reply by the request's attachment
                payload = response if isinstance(response, bytes) else self.types.encode(response, response_type)
                with query:
                    query.reply(query.key_expr, payload, attachment=attachment)

            handler(request, reply)

        key = self.wire.key(ros_name, srvtype)
        self._declared.append(self.session.declare_queryable(key, on_query, complete=True))
        self._announce("service", ros_name, srvtype)

    def client(self, ros_name: str, srvtype: str) -> ServiceClient:
        """A service client: ``call(request, timeout)`` returns the decoded response."""
        self._announce("client", ros_name, srvtype)
        return ServiceClient(self, ros_name, srvtype)

    def close(self) -> None:
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except Exception:  # noqa: BLE001 - the session may already be closing
                pass
        self._declared.clear()


class Publisher:
    def __init__(self, raw, typename: str, gid: Gid | None, types):
        self.raw, self.typename, self.gid, self.types = raw, typename, gid, types

    def publish(self, message) -> None:
        """A message, or its CDR bytes already written."""
        payload = message if isinstance(message, bytes) else self.types.encode(message, self.typename)
        if self.gid is None:
            self.raw.put(payload)
        else:
            self.raw.put(payload, attachment=self.gid.attachment())


class ServiceClient:
    def __init__(self, node: Node, ros_name: str, srvtype: str):
        self.node, self.srvtype = node, srvtype
        self.service = node.wire.name(ros_name)
        self.key = node.wire.key(ros_name, srvtype)
        self.gid = Gid() if node.wire.mode == "rmw_zenoh" else None

    def call(self, request, timeout: float = 10.0):
        """The response; TimeoutError when no server answered, ValueError when one refused or
        answered bytes that do not decode."""
        payload = self.call_cdr(self.node.types.encode(request, f"{self.srvtype}_Request"), timeout)
        return self.node.types.decode(payload, f"{self.srvtype}_Response")

    def call_cdr(self, request: bytes, timeout: float = 10.0) -> bytes:
        """``call`` on CDR already written: the response's bytes, not decoded."""
        attachment = self.gid.attachment() if self.gid is not None else None
        for reply in self.node.session.get(self.key, payload=request, attachment=attachment, timeout=timeout):
            if reply.ok is None:
                raise ValueError(f"{self.service}: {reply.err.payload.to_bytes().decode(errors='replace')}")
            return reply.ok.payload.to_bytes()
        raise TimeoutError(f"{self.service}: no answer within {timeout:g} s")
