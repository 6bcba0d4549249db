"""Pinned publishers: a node takes each control-critical input from one publisher only.

Without DDS security (docs/SECURITY.md) any process on the ROS domain can publish on any
topic, and a subscriber receives from every matched writer alike: plausible ``joint_states``
from a second process made impedance_setpoint follow a fake q_m and drop the held object. So
each node *pins* the publisher of every control-critical input (joint_states, torques,
set-points, hand_pose, sdf_grid, gravity_ramp, hand_epoch) and takes messages only while that
publisher is the only one on the topic.

Identity. rclpy (Jazzy) hands a subscription callback no publisher identity per message: its
MessageInfo carries only ``source_timestamp``, ``received_timestamp`` and the sequence numbers
(rmw's ``publisher_gid`` is not passed through). What identifies a publisher is therefore the
graph: ``get_publishers_info_by_topic`` lists each writer's endpoint GID and node. The rule
below uses the graph's GIDs plus the subscription's DDS matched-writer count
(``Subscription.get_publisher_count``), which DDS raises before it delivers the first sample
of a new writer, so a message is taken only while exactly one writer, the pinned one, is
matched: a message that may come from anyone else is never used.

Per topic, with P the graph's publisher endpoints and m the matched-writer count
(n = max(|P|, m)), the state after each look at the graph (``TopicPin.observe``):

    nothing pinned     n = 0: NO_PUBLISHER; n = 1: pin P's one GID -> PINNED;
                       n >= 2: CONFLICT (nobody is pinned while several publish)
    pinned g           P = {g}, m <= 1: PINNED
                       n = 0 (g gone, nobody else): LOST (nothing arrives; not a conflict)
                       g in P, n >= 2: CONFLICT (a second publisher appeared)
                       g not in P, one publisher of the *same node* (namespace and name) as
                       g, both known to the graph: the pinned node restarted: re-pinned to
                       the new GID (counted in ``repins``, a warning), PINNED
                       g not in P otherwise: FOREIGN (someone else publishes in its place)

A message is taken (``TopicPin.accepts``) only in PINNED with m <= 1, and only if DDS received
it after the look that last found the topic safe again: a message received while a second
publisher was matched can be taken late by a busy executor, after that publisher has gone, when
the count and the graph show the pinned one alone. Every other message is counted in
``refused`` and dropped. CONFLICT and FOREIGN are the *unsafe* states: the node goes to its
safe state (impedance_setpoint publishes no set-point, torque_predictor no torques, sim_bridge
holds the last valid set-point, the voxelizer publishes no grid) and reports ERROR on
/diagnostics (status ``"<node>: input publishers"``); it leaves it by itself when the graph
shows the pinned publisher alone again (the other process stopped). ``entered_unsafe`` counts
the entries. A managed node forgets its pins at deactivation and pins afresh at activation; a
plain node pins at the first look that shows one publisher.

A node restarted after a crash (SIGKILL: no clean goodbye) shows in the graph next to its dead
endpoints until DDS drops them (the participant's lease; Fast DDS's default lease duration is
20 s): the topic has two publishers for that long and its consumers hold their safe state; a
clean restart (the node's endpoints removed at its exit) is re-pinned at once.

What this protects against: a second process publishing on an input topic (a test script, a
replayed bag, a second driver started by mistake, a rogue publisher): the node refuses to
follow either and says so. What it cannot protect against (needs SROS2's authentication): a
process that publishes *instead of* the pinned one under the same node name after it died, or
one that was already the only publisher when the node pinned.

When the graph is read: at pinning, on every matched event of a pinned subscription (a
writer matched or went), and once a second by the node's pin timer (``PublisherPins``), which
also publishes the status. The graph query costs about 0.2 ms, so it is not made per message;
the matched count, read per message, is a counter (about 1 us).
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

#: the status name's ``<what>`` (``"<node name>: input publishers"``)
STATUS_WHAT = "input publishers"
#: the graph's node name of an endpoint whose node it does not know yet (rmw's placeholder)
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"
#: seconds between two graph checks of the pin timer (and its status reports)
CHECK_PERIOD_S = 1.0


class PinState(str, enum.Enum):
    NO_PUBLISHER = "no publisher"
    PINNED = "pinned"
    LOST = "pinned publisher gone"
    CONFLICT = "conflict"
    FOREIGN = "foreign publisher"


UNSAFE_STATES = (PinState.CONFLICT, PinState.FOREIGN)


@dataclass(frozen=True)
class Endpoint:
    """One publisher endpoint of the graph: its GID (hex) and its node's full name."""

    gid: str
    node: str

    def __str__(self) -> str:
        return f"{self.node} (gid {self.gid[-12:]})"

    @property
    def named(self) -> bool:
        """The graph knows its node (a new endpoint's node is unknown for a moment)."""
        return UNKNOWN_NODE not in self.node


@dataclass
class TopicPin:
    """The pin of one topic (the rule of the module docstring); pure, without ROS."""

    topic: str
    state: PinState = PinState.NO_PUBLISHER
    pinned: Endpoint | None = None
    #: the graph's publishers at the last look
    publishers: tuple[Endpoint, ...] = ()
    #: why the state is what it is (one line)
    reason: str = "no publisher seen yet"
    #: messages dropped because the topic was not PINNED with one matched writer
    refused: int = 0
    #: messages taken
    accepted: int = 0
    #: entries into CONFLICT or FOREIGN
    entered_unsafe: int = 0
    #: re-pins to a restarted pinned node
    repins: int = 0
    #: when (system clock, ns) the last look found the topic safe again after CONFLICT or
    #: FOREIGN: a message received before it is refused (``accepts``)
    unsafe_until_ns: int | None = None
    #: messages refused for that (received while the topic was unsafe, taken after)
    stale: int = 0
    #: one line per noteworthy change since the last ``take_events`` (for the node's log)
    events: list[tuple[str, str]] = field(default_factory=list)

    @property
    def unsafe(self) -> bool:
        return self.state in UNSAFE_STATES

    def _set(self, state: PinState, reason: str) -> None:
        self.state, self.reason = state, reason

    def unpin(self) -> None:
        """Forget the pinned publisher (a managed node's deactivation): the next look pins."""
        self.pinned, self.state, self.reason = None, PinState.NO_PUBLISHER, "not pinned"

    def observe(self, publishers: Sequence[Endpoint], matched: int | None = None,
                now_ns: int | None = None) -> bool:
        """Apply the rule to the graph's ``publishers`` of the topic and the subscription's
        matched-writer count ``matched`` (None: unknown) at ``now_ns`` (system clock; None:
        unknown); returns whether the state changed."""
        pubs = tuple(publishers)
        gids = {p.gid for p in pubs}
        n = max(len(gids), matched or 0)
        if self.pinned is not None and not self.pinned.named:  # its node known by now?
            self.pinned = next((p for p in pubs if p.gid == self.pinned.gid), self.pinned)
        before = (self.state, self.pinned)
        others = [p for p in pubs if self.pinned is None or p.gid != self.pinned.gid]
        if self.pinned is None:
            if n == 0:
                self._set(PinState.NO_PUBLISHER, "no publisher")
            elif n == 1 and len(pubs) == 1:
                self.pinned = pubs[0]
                self._set(PinState.PINNED, f"pinned {pubs[0]}")
                self.events.append(("info", f"{self.topic}: pinned {pubs[0]}"))
            elif n == 1:  # matched before the graph lists it: look again later
                self._set(PinState.NO_PUBLISHER, "a publisher matched, not yet in the graph")
            else:
                self._set(PinState.CONFLICT, f"{n} publishers, none pinned: "
                          + ", ".join(map(str, pubs)))
        elif gids == {self.pinned.gid} and n <= 1:
            self._set(PinState.PINNED, f"pinned {self.pinned}")
        elif n == 0:
            self._set(PinState.LOST, f"pinned {self.pinned} gone, no publisher")
        elif self.pinned.gid in gids:
            named = ", ".join(map(str, others)) or f"{n - 1} not yet in the graph"
            self._set(PinState.CONFLICT, f"second publisher: {named} besides pinned "
                      f"{self.pinned}")
        elif n == 1 and len(pubs) == 1 and pubs[0].named and pubs[0].node == self.pinned.node:
            old, self.pinned = self.pinned, pubs[0]
            self.repins += 1
            self._set(PinState.PINNED, f"pinned {self.pinned}")
            self.events.append(("warning", f"{self.topic}: pinned publisher {old} gone, its "
                                           f"node restarted: re-pinned {self.pinned}"))
        else:
            self._set(PinState.FOREIGN, f"pinned {self.pinned} gone; not accepted: "
                      + (", ".join(map(str, others)) or f"{n} unlisted"))
        self.publishers = pubs
        changed = (self.state, self.pinned) != before
        if changed and self.unsafe and before[0] not in UNSAFE_STATES:
            self.entered_unsafe += 1
            self.events.append(("error", f"{self.topic}: {self.reason}"))
        elif changed and before[0] in UNSAFE_STATES and not self.unsafe:
            self.events.append(("info", f"{self.topic}: {self.reason} again ({self.state.value})"))
            if now_ns is not None:
                self.unsafe_until_ns = int(now_ns)
        return changed

    def accepts(self, matched: int | None = None, received_ns: int | None = None) -> bool:
        """Whether a message that just arrived may be used: PINNED and at most one matched
        writer (else it is counted in ``refused``). A matched count above one while PINNED
        means a writer the graph does not list yet: CONFLICT at once.

        ``received_ns``: when DDS received the message (system clock; rmw's
        ``received_timestamp``). A message received before the look that found the topic safe
        again (``unsafe_until_ns``) is refused too (counted in ``stale``): taken late (a busy
        executor), it may be the second publisher's, which has left in the meantime, so that
        the count and the graph no longer show it."""
        if self.state == PinState.PINNED and matched is not None and matched > 1:
            self.observe(self.publishers, matched)
        if self.state == PinState.PINNED:
            if received_ns and self.unsafe_until_ns is not None \
                    and received_ns <= self.unsafe_until_ns:
                self.stale += 1
                self.refused += 1
                return False
            self.accepted += 1
            return True
        self.refused += 1
        return False

    def take_events(self) -> list[tuple[str, str]]:
        out, self.events = self.events, []
        return out

    def describe(self) -> dict:
        return {"state": self.state.value, "reason": self.reason,
                "pinned": None if self.pinned is None else str(self.pinned),
                "publishers": len(self.publishers), "accepted": self.accepted,
                "refused": self.refused, "stale": self.stale,
                "entered_unsafe": self.entered_unsafe, "repins": self.repins}


def status_level(pins: Iterable[TopicPin]) -> tuple[bytes, str]:
    """(level, message) of a node's pin status: ERROR while a pin is CONFLICT or FOREIGN
    (the node is in its safe state), OK otherwise."""
    from tmd_torque.ros import diagnostics as diag
    pins = list(pins)
    bad = [p for p in pins if p.unsafe]
    if bad:
        return diag.ERROR, "safe state (inputs refused): " + "; ".join(
            f"{p.topic}: {p.reason}" for p in bad)
    return diag.OK, ", ".join(f"{p.topic} {p.state.value}" for p in pins) or "no pinned inputs"


class PublisherPins:
    """The node glue: pinned subscriptions of one node, the pin timer and the status.

    ``enabled`` false (parameter ``pin_publishers``): every message is taken as before, no
    status is published. ``on_change(pins)`` is called after a look that changed a
    state (the node enters or leaves its safe state there)."""

    def __init__(self, node, enabled: bool = True,
                 on_change: Callable[[PublisherPins], None] | None = None) -> None:
        self.node, self.enabled, self.on_change = node, bool(enabled), on_change
        self.pins: dict[str, TopicPin] = {}
        self._subs: dict[str, object] = {}
        self._status_pub = None

    # -- making --------------------------------------------------------------------------
    def subscribe(self, msg_type, topic: str, handler, qos, draining: bool = False, **kwargs):
        """A subscription whose messages reach ``handler`` only while ``topic``'s pin accepts
        them (``draining``: through ``node_main.subscribe_draining``); returns it."""
        from rclpy.event_handler import SubscriptionEventCallbacks

        from tmd_torque.ros.node_main import subscribe_draining

        def gated(msg, info):  # two arguments: rclpy hands the message's info too
            if self.accepts(topic, info):
                handler(msg)

        events = SubscriptionEventCallbacks(matched=lambda _info: self.check())
        if draining:
            sub = subscribe_draining(self.node, msg_type, topic, gated, qos, with_info=True,
                                     event_callbacks=events, **kwargs)
        else:
            sub = self.node.create_subscription(msg_type, topic, gated, qos,
                                                event_callbacks=events, **kwargs)
        self._subs[topic] = sub
        self.pins[topic] = TopicPin(sub.topic_name)
        return sub

    def make_monitor(self) -> list:
        """The /diagnostics publisher and the pin timer (CHECK_PERIOD_S: look at the graph,
        publish the status); returns them, for a managed node to own (none while disabled)."""
        if not self.enabled:  # pinning off: no look at the graph, no status
            return []
        from tmd_torque.ros import diagnostics as diag
        self._status_pub = self.node.create_publisher(
            diag.DiagnosticArray, diag.DIAGNOSTICS_TOPIC, diag.DIAGNOSTICS_QOS)
        timer = self.node.create_timer(CHECK_PERIOD_S, self._on_timer)
        return [self._status_pub, timer]

    # -- using ---------------------------------------------------------------------------
    @property
    def unsafe(self) -> bool:
        """True while an input is CONFLICT or FOREIGN: the node holds its safe state."""
        return self.enabled and any(p.unsafe for p in self.pins.values())

    def unsafe_reason(self) -> str:
        return "; ".join(f"{p.topic}: {p.reason}" for p in self.pins.values() if p.unsafe)

    def accepts(self, topic: str, info: dict | None = None) -> bool:
        """Whether the message just taken on ``topic`` (with its rmw ``info``) may be used."""
        if not self.enabled:
            return True
        pin = self.pins[topic]
        matched = self._subs[topic].get_publisher_count()
        if pin.pinned is None and pin.state == PinState.NO_PUBLISHER and matched >= 1:
            self.check()  # a first writer matched before the graph listed it: look now
        received_ns = info.get("received_timestamp") if isinstance(info, dict) else None
        ok = pin.accepts(matched, received_ns)
        if pin.events:  # the matched count showed an unlisted writer: CONFLICT now
            self._changed()
        return ok

    def repin(self) -> None:
        """Forget every pin and pin afresh from the graph now (a managed node's activation)."""
        for pin in self.pins.values():
            pin.unpin()
        self.check(force_report=True)

    def unpin(self) -> None:
        for pin in self.pins.values():
            pin.unpin()

    def _endpoints(self, topic: str) -> list[Endpoint]:
        infos = self.node.get_publishers_info_by_topic(self.pins[topic].topic)
        return [Endpoint(bytes(i.endpoint_gid).hex(),
                         f"{i.node_namespace.rstrip('/')}/{i.node_name}") for i in infos]

    def check(self, force_report: bool = False) -> bool:
        """Look at the graph for every pinned topic; on a change log it, call ``on_change``
        and publish the status. Returns whether anything changed."""
        if not self.enabled:
            return False
        changed = False
        for topic, pin in self.pins.items():
            try:
                sub = self._subs[topic]
                changed |= pin.observe(self._endpoints(topic), sub.get_publisher_count(),
                                       time.time_ns())
            except Exception as err:  # a destroyed subscription or context: look next time
                self.node.get_logger().warning(f"pin check of {topic} failed: {err}",
                                               throttle_duration_sec=5.0)
        if changed:
            self._changed()
        elif force_report:
            self.publish_status()
        return changed

    def _changed(self) -> None:
        log = self.node.get_logger()
        for pin in self.pins.values():
            for kind, line in pin.take_events():
                # one call site per severity (rclpy refuses a call site that changes it)
                if kind == "error":
                    log.error(line)
                elif kind == "warning":
                    log.warning(line)
                else:
                    log.info(line)
        if self.on_change is not None:
            self.on_change(self)
        self.publish_status()

    def _on_timer(self) -> None:
        try:
            if not self.check():
                self.publish_status()
        except Exception as err:  # the timer never kills the node
            self.node.get_logger().error(f"pin timer: {type(err).__name__}: {err}",
                                         throttle_duration_sec=5.0)

    def status_content(self) -> dict:
        return {"enabled": self.enabled, "unsafe": self.unsafe,
                **{p.topic: p.describe() for p in self.pins.values()}}

    def publish_status(self) -> None:
        if self._status_pub is None:
            return
        from tmd_torque.ros import diagnostics as diag
        def rule(_content):
            return status_level(self.pins.values())

        status = diag.status_to_diagnostic(f"{self.node.get_name()}: {STATUS_WHAT}",
                                           self.node.get_name(), self.status_content(), rule)
        self._status_pub.publish(diag.diagnostic_array(
            [status], stamp=self.node.get_clock().now().to_msg()))
