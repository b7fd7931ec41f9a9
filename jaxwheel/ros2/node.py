"""A DDS participant that publishes and subscribes ROS 2 topics (issue 22).

:class:`Ros2Node` owns one cyclonedds DomainParticipant on a ROS domain id. Its publishers write
ROS 2 messages (:mod:`jaxwheel.ros2.messages`) to ``rt/<name>``; its subscribers either call a
function for every sample, one at a time and in order, on cyclonedds' listener thread (those
already there when the subscriber is made, on the thread making it), or keep samples for
:meth:`Subscriber.take` / :meth:`Subscriber.latest` polling.

The network: with neither ``interface`` nor ``peers`` the participant uses cyclonedds' own
configuration (``CYCLONEDDS_URI``, else its defaults: the first multicast-capable interface). An
``interface`` (a name such as ``eth0``/``lo`` or an IP address) and unicast ``peers`` (addresses
to discover, for networks without multicast) build the XML configuration of the domain here
instead; cyclonedds allows one configuration per domain id in a process.
"""

import logging
import os
import socket
import threading
from xml.sax.saxutils import quoteattr

from cyclonedds.core import DDSException, Listener
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.internal import InvalidSample
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from jaxwheel.errors import ConfigError
from jaxwheel.ros2 import qos as ros_qos
from jaxwheel.ros2.network import is_ip, peer_problem
from jaxwheel.ros2.topics import dds_topic_name

log = logging.getLogger(__name__)

# Samples per reader take, and takes per Subscriber.take (bounds one call under a flood).
TAKE_BATCH = 64
MAX_TAKE_BATCHES = 64
MAX_DOMAIN_ID = 232  # ROS 2's limit: DDS's port mapping keeps domain ids 0..232 on valid ports


def cyclonedds_config(interface: str | None = None, peers: tuple[str, ...] = ()) -> str | None:
    """The cyclonedds XML for one network interface and unicast discovery peers (None: neither)."""
    if not interface and not peers:
        return None
    general = ""
    if interface:
        attr = "address" if is_ip(interface) else "name"
        general = ("<General><Interfaces>"
                   f"<NetworkInterface {attr}={quoteattr(interface)}/>"
                   "</Interfaces></General>")
    discovery = ""
    if peers:
        peer_xml = "".join(f"<Peer address={quoteattr(p)}/>" for p in peers)
        # participant indices let several participants on one host find each other by unicast
        discovery = (f"<Discovery><ParticipantIndex>auto</ParticipantIndex>"
                     f"<Peers>{peer_xml}</Peers></Discovery>")
    return f'<CycloneDDS><Domain Id="any">{general}{discovery}</Domain></CycloneDDS>'


def check_interface(interface: str | None) -> None:
    """A clear error for an interface name this host does not have (cyclonedds' is vague)."""
    if not interface or is_ip(interface):
        return
    names = [name for _, name in socket.if_nameindex()]
    if interface not in names:
        raise ConfigError(f"ROS 2 network interface {interface!r}: no such interface on this "
                          f"host (it has {', '.join(names)}); give a name or an IP address")


# One Domain (configuration) per domain id per process, kept alive while participants use it.
_domains: dict[int, tuple[str | None, Domain | None]] = {}
_domains_lock = threading.Lock()


def _configure_domain(domain_id: int, config: str | None) -> None:
    with _domains_lock:
        if domain_id in _domains:
            if _domains[domain_id][0] != config:
                raise ConfigError(
                    f"ROS 2 domain {domain_id}: already configured in this process with "
                    f"{_domains[domain_id][0]!r}, asked for {config!r} (one network "
                    "configuration per domain id per process)")
            return
        try:
            domain = Domain(domain_id, config) if config is not None else None
        except DDSException as exc:
            raise ConfigError(f"ROS 2 domain {domain_id}: cyclonedds rejected the network "
                              f"configuration {config!r}: {exc}") from exc
        _domains[domain_id] = (config, domain)


def check_peers(peers) -> tuple[str, ...]:
    """The unicast discovery peers as a tuple; a ConfigError naming a bad one."""
    peers = (peers,) if isinstance(peers, str) else tuple(peers)
    for address in peers:
        if (problem := peer_problem(address)) is not None:
            raise ConfigError(f"ROS 2 peers: {problem}")
    return peers


def _check_domain_id(domain_id) -> int:
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not (
            0 <= domain_id <= MAX_DOMAIN_ID):
        raise ConfigError(f"ROS 2 domain_id {domain_id!r}: expected an integer 0..{MAX_DOMAIN_ID} "
                          "(ROS_DOMAIN_ID)")
    return domain_id


class Publisher:
    """Writes one message type to one topic."""

    def __init__(self, writer: DataWriter, name: str) -> None:
        self._writer = writer
        self.name = name

    def publish(self, msg) -> None:
        self._writer.write(msg)

    def matched(self) -> int:
        """How many readers (ours or remote) this writer is matched with now."""
        return len(self._writer.get_matched_subscriptions())


class Subscriber:
    """Reads one message type from one topic: a callback per sample, or polling.

    Samples that do not decode (a publisher whose type only shares the name) are dropped and
    counted in ``undecodable``; a callback's exception is logged, counted in ``failed`` and
    does not stop later samples.
    """

    def __init__(self, on_message=None) -> None:
        self._on_message = on_message
        self.lock = threading.Lock()  # one handler call at a time, samples in order
        self._reader: DataReader | None = None
        self.name = ""
        self.undecodable = 0
        self.failed = 0

    def _attach(self, reader: DataReader, name: str) -> None:
        self._reader, self.name = reader, name

    def take(self) -> list:
        """Every sample received since the last take, oldest first (at most the reader's
        history depth: keep-last readers drop the oldest when full)."""
        samples = []
        for _ in range(MAX_TAKE_BATCHES):
            try:
                got = self._reader.take(TAKE_BATCH)
            except Exception as exc:  # a sample that does not decode into our type: the batch
                self.undecodable += 1  # it came in is lost (taken from the reader)
                log.warning("ROS 2 %s: dropped samples that do not decode: %s", self.name, exc)
                continue
            # InvalidSample: a state change (e.g. the last writer left), not a message
            samples.extend(s for s in got if not isinstance(s, InvalidSample))
            if len(got) < TAKE_BATCH:
                break
        return samples

    def latest(self):
        """The newest sample since the last take (older ones are dropped), or None."""
        samples = self.take()
        return samples[-1] if samples else None

    def matched(self) -> int:
        """How many writers this reader is matched with now."""
        return len(self._reader.get_matched_publications())

    def _data_available(self, _reader=None) -> None:
        if self._reader is None:  # before _attach: Ros2Node.subscriber takes them right after
            return
        with self.lock:
            for msg in self.take():
                try:
                    self._on_message(msg)
                except Exception:
                    self.failed += 1
                    log.exception("ROS 2 %s: the message handler failed", self.name)


class Ros2Node:
    """One DDS participant on ROS domain ``domain_id``; see the module docstring."""

    def __init__(self, domain_id: int = 0, interface: str | None = None,
                 peers: tuple[str, ...] = ()) -> None:
        self.domain_id = _check_domain_id(domain_id)
        check_interface(interface)
        peers = check_peers(peers)
        _configure_domain(self.domain_id, cyclonedds_config(interface, peers))
        try:
            self.participant = DomainParticipant(self.domain_id)
        except DDSException as exc:  # cyclonedds printed its own reason on stderr
            uri = os.environ.get("CYCLONEDDS_URI", "")
            where = f" (CYCLONEDDS_URI={uri!r})" if uri and not interface and not peers else ""
            raise ConfigError(f"ROS 2 domain {self.domain_id}: cyclonedds could not start a "
                              f"participant{where}: {exc}") from None
        self._topics: dict[str, Topic] = {}
        self._entities: list = []

    def _topic(self, name: str, msg_type: type) -> Topic:
        dds_name = dds_topic_name(name)
        topic = self._topics.get(dds_name)
        if topic is None:
            topic = self._topics[dds_name] = Topic(self.participant, dds_name, msg_type)
        elif topic.data_type is not msg_type:
            raise ConfigError(f"ROS 2 topic {name}: already used with type "
                              f"{topic.data_type.__name__}, asked for {msg_type.__name__}")
        return topic

    def publisher(self, name: str, msg_type: type, qos: Qos = ros_qos.DEFAULT) -> Publisher:
        writer = DataWriter(self.participant, self._topic(name, msg_type), qos=qos)
        self._entities.append(writer)
        return Publisher(writer, name)

    def subscriber(self, name: str, msg_type: type, qos: Qos = ros_qos.DEFAULT,
                   on_message=None) -> Subscriber:
        """``on_message(msg)`` runs on cyclonedds' listener thread; without it, poll ``take()``.

        Samples already there when the reader is made (a transient-local writer's, which do not
        trigger the listener) are handled here, on the caller's thread."""
        sub = Subscriber(on_message)
        listener = Listener(on_data_available=sub._data_available) if on_message else None
        reader = DataReader(self.participant, self._topic(name, msg_type), qos=qos,
                            listener=listener)
        sub._attach(reader, name)
        self._entities.append(reader)
        if on_message is not None:
            sub._data_available()
        return sub

    def close(self) -> None:
        """Deletes the participant and everything it created (readers stop calling back)."""
        self._entities.clear()
        self._topics.clear()
        participant, self.participant = self.participant, None
        if participant is not None:
            participant.__del__()  # dds_delete: the participant and its readers/writers, now

    def __enter__(self) -> "Ros2Node":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
