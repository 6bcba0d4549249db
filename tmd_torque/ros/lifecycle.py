"""Managed (lifecycle) nodes: the node side (``ManagedNode``) and the manager side
(``LifecycleClient``) of the standard ROS 2 node lifecycle.

A real-time controller in ROS 2 is a managed node (ros2_control's controllers are): it is
started, then configured, activated, deactivated and cleaned up by a manager over the standard
services ``/<node>/change_state`` (lifecycle_msgs/srv/ChangeState) and ``/<node>/get_state``
(lifecycle_msgs/srv/GetState), which rclpy's ``LifecycleNode`` serves. The primary states and
what the suite's managed nodes (impedance_setpoint, torque_predictor) do in each:

    unconfigured  parameters declared, nothing else: no topic, no service of the node's own
    inactive      configured: parameters read and checked, models loaded, publishers,
                  subscriptions, services and timers created; inputs are taken, nothing is
                  published (lifecycle publishers drop what they are given), services answer
                  success=false "not active"
    active        serving: the node publishes and answers
    finalized     shut down (the end of the process)

Transitions: configure (unconfigured -> inactive; a failure, e.g. a bad parameter or corrupt
weights, returns FAILURE with a log line saying why and leaves the node unconfigured, having
released whatever it had made), activate (inactive -> active), deactivate (active ->
inactive), cleanup (inactive -> unconfigured: releases what configure made), shutdown (any ->
finalized; ``run_node`` triggers it when the process stops: ``ManagedNode.close``).

An invalid transition request (e.g. activate while active, or an unknown id or label) on the
raw ``~/change_state`` service answers success=false with a warning, and the node lives on:
Jazzy's rclpy raises RCLError from the service callback for it, which ends the process
(ros2/rclpy#1209, fixed after Jazzy); ``ManagedNode`` wraps the callback
(``_checked_change_state``).

``autostart`` (bool parameter, default true): the node configures and activates itself in its
constructor, so that ``ros2 run tmd_torque <node>`` (or the launch file, which has no lifecycle
manager) works without one; a configure that fails then raises its error and the process exits
with it, as before the nodes were managed. ``bringup`` is the suite's lifecycle manager: it
starts the managed nodes with ``autostart:=false`` and drives the transitions itself
(``LifecycleClient.bring_up`` / ``wind_down``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.client import Client
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecyclePublisher, TransitionCallbackReturn
from rclpy.publisher import Publisher
from rclpy.service import Service
from rclpy.subscription import Subscription
from rclpy.timer import Timer

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE

#: primary state labels, as GetState and the state machine name them
UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED = "unconfigured", "inactive", "active", "finalized"
STATE_LABELS = {State.PRIMARY_STATE_UNCONFIGURED: UNCONFIGURED,
                State.PRIMARY_STATE_INACTIVE: INACTIVE,
                State.PRIMARY_STATE_ACTIVE: ACTIVE,
                State.PRIMARY_STATE_FINALIZED: FINALIZED}
#: transition name -> (lifecycle_msgs/Transition id, the primary state it leads to)
TRANSITIONS = {"configure": (Transition.TRANSITION_CONFIGURE, INACTIVE),
               "activate": (Transition.TRANSITION_ACTIVATE, ACTIVE),
               "deactivate": (Transition.TRANSITION_DEACTIVATE, INACTIVE),
               "cleanup": (Transition.TRANSITION_CLEANUP, UNCONFIGURED)}


class ManagedNode(LifecycleNode):
    """An rclpy lifecycle node with the states of the module docstring.

    A subclass declares its parameters in its constructor (``tmd_torque.ros.parameters.
    NodeParameters``: its schema plus ``autostart``; while active only the dynamic ones may
    change), then calls ``start_up()`` last, and implements:

    ``_configure()``  read and check the parameters, load what it needs, create its entities
                      (each through ``own()``, publishers with ``create_lifecycle_publisher``,
                      timers cancelled); raise to fail (the error is logged, everything owned
                      is released, the node stays unconfigured);
    ``_activate()`` / ``_deactivate()``  start / stop serving (timers, latches);
    ``_release()``    (optional, extend with super()) drop what ``_configure`` made besides the
                      owned entities;
    ``summary()``     one line for the log: what the node was configured with.
    """

    def __init__(self, node_name: str, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._owned: list = []
        #: why the last configure failed (None after a successful one)
        self.configure_error: BaseException | None = None
        #: change_state requests refused as not valid from the current state
        self.invalid_transitions = 0
        service = getattr(self, "_service_change_state", None)
        if service is not None:  # rclpy#1209 (module docstring)
            service.callback = self._checked_change_state(service.callback)

    def _checked_change_state(self, callback):
        """``callback`` (rclpy's change_state handler) behind a check that the requested
        transition (id, or label if given) is available from the current state; an invalid
        one answers success=false instead of raising RCLError out of the executor."""
        def checked(request, response):
            available = self._state_machine.available_transitions  # (id, label, ...)
            wanted = request.transition.label or request.transition.id
            ok = any(t[1] == wanted if request.transition.label else t[0] == wanted
                     for t in available)
            if ok:
                try:
                    return callback(request, response)
                except _rclpy.RCLError as err:  # raced: refused by rcl all the same
                    reason = str(err).splitlines()[0]
            else:
                reason = (f"not available from {self.lifecycle_state} (available: "
                          f"{', '.join(t[1] for t in available) or 'none'})")
            self.invalid_transitions += 1
            self.get_logger().warning(f"change_state {wanted!r} refused: {reason}")
            response.success = False
            return response
        return checked

    # -- for subclasses ------------------------------------------------------------------------
    def own(self, entity):
        """Register an entity made by ``_configure`` (publisher, subscription, service, timer,
        client) so that cleanup, shutdown and a failed configure destroy it; returns it."""
        self._owned.append(entity)
        return entity

    def summary(self) -> str:
        return ""

    def _configure(self) -> None:
        raise NotImplementedError

    def _activate(self) -> None:
        pass

    def _deactivate(self) -> None:
        pass

    def _release(self) -> None:
        """Destroy every owned entity (newest first)."""
        while self._owned:
            entity = self._owned.pop()
            if isinstance(entity, LifecyclePublisher):
                self.destroy_lifecycle_publisher(entity)
            elif isinstance(entity, Publisher):
                self.destroy_publisher(entity)
            elif isinstance(entity, Subscription):
                self.destroy_subscription(entity)
            elif isinstance(entity, Service):
                self.destroy_service(entity)
            elif isinstance(entity, Timer):
                self.destroy_timer(entity)
            elif isinstance(entity, Client):
                self.destroy_client(entity)
            else:
                raise TypeError(f"cannot release {entity!r}")

    def start_up(self) -> None:
        """The end of the constructor: with ``autostart`` configure and activate (a failing
        configure raises its error after destroying the node), then log ``<name> up: ...``
        with the state reached."""
        name = self.get_name()
        if self.get_parameter("autostart").value:
            if self.trigger_configure() != SUCCESS:
                err = self.configure_error or RuntimeError(f"{name}: configure failed")
                self.destroy_node()
                raise err
            if self.trigger_activate() != SUCCESS:
                self.destroy_node()
                raise RuntimeError(f"{name}: activate failed (autostart)")
            self.get_logger().info(f"{name} up: active (autostart)")
        else:
            self.get_logger().info(
                f"{name} up: unconfigured (autostart false): configure and activate it over "
                f"{self.get_fully_qualified_name()}/change_state")

    # -- state ---------------------------------------------------------------------------------
    @property
    def lifecycle_state(self) -> str:
        """The current primary (or transition) state's label, e.g. ``active``."""
        return self._state_machine.current_state[1]

    @property
    def is_active(self) -> bool:
        return self.lifecycle_state == ACTIVE

    # -- transition callbacks (rclpy.lifecycle) --------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        try:
            self._configure()
        except Exception as err:  # a bad parameter, corrupt weights: FAILURE, unconfigured
            self.configure_error = err
            self.get_logger().error(
                f"configure failed, {self.get_name()} stays unconfigured: "
                f"{type(err).__name__}: {err}")
            self._release_quietly()
            return FAILURE
        self.configure_error = None
        self.get_logger().info(f"configured: {self.summary()}")
        return super().on_configure(state)

    def on_activate(self, state) -> TransitionCallbackReturn:
        ret = super().on_activate(state)  # enables the lifecycle publishers
        if ret != SUCCESS:
            return ret
        try:
            self._activate()
        except Exception as err:
            self.get_logger().error(f"activate failed: {type(err).__name__}: {err}")
            super().on_deactivate(state)
            return FAILURE
        return SUCCESS

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        try:
            self._deactivate()
        finally:
            ret = super().on_deactivate(state)  # lifecycle publishers drop from now on
        return ret

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._release()
        self.get_logger().info("cleaned up: unconfigured")
        return super().on_cleanup(state)

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        if state.label == ACTIVE:
            self._deactivate()
        self._release()
        self.get_logger().info(f"shut down (from {state.label}): finalized")
        return super().on_shutdown(state)

    def on_error(self, state) -> TransitionCallbackReturn:
        self.get_logger().error(f"error in a transition from {state.label}: released, "
                                "unconfigured")
        self._release_quietly()
        return SUCCESS  # -> unconfigured

    def _release_quietly(self) -> None:
        try:
            self._release()
        except Exception as err:  # releasing half-made entities must not mask the cause
            self.get_logger().error(f"release failed: {type(err).__name__}: {err}")

    def close(self) -> None:
        """The shutdown transition when the process stops (``node_main.run_node``): from any
        primary state to finalized, releasing everything. With the context already down (a
        signal's shutdown) the transition cannot publish its event: the entities are released
        directly."""
        if self.lifecycle_state not in (UNCONFIGURED, INACTIVE, ACTIVE):
            return
        try:
            self.trigger_shutdown()
        except Exception:  # the context is down (rclpy's signal handler): release directly
            self._release_quietly()  # (no log line: /rosout is gone with the context)


#: how long a lifecycle client waits for its service before it is made afresh (s)
RENEW_CLIENT_S = 5.0


class LifecycleError(RuntimeError):
    """A transition of a managed node failed or did not reach its state; the message names
    the node."""


class LifecycleClient:
    """The manager side: ChangeState / GetState calls to managed nodes from ``node``.

    ``spin(future, timeout_s)`` spins ``node`` until the future is done or the time is up
    (e.g. ``lambda f, t: executor.spin_until_future_complete(f, timeout_sec=t)``); without
    it, ``node`` is spun elsewhere (a background thread) and the calls only wait."""

    def __init__(self, node, spin: Callable[[object, float], None] | None = None) -> None:
        self.node, self.spin = node, spin
        self._clients: dict[tuple[str, str], Client] = {}

    def _client(self, name: str, srv_type, service: str) -> Client:
        key = (name, service)
        if key not in self._clients:
            # <node>/<service> in the calling node's namespace (bringup --namespace), resolved
            self._clients[key] = self.node.create_client(
                srv_type, self.node.resolve_service_name(f"{name}/{service}"))
        return self._clients[key]

    def _renew(self, client: Client) -> Client:
        """Destroy ``client`` and make a new one for the same service (same cache key)."""
        key = next(k for k, c in self._clients.items() if c is client)
        self.node.destroy_client(client)
        self._clients[key] = self.node.create_client(client.srv_type, client.srv_name)
        return self._clients[key]

    def _call(self, client: Client, request, timeout_s: float, attempt_s: float | None = None):
        """Call and wait for the answer (see ``_call_counted``)."""
        return self._call_counted(client, request, timeout_s, attempt_s)[0]

    def _graph(self, srv_name: str) -> str:
        """What the graph says about ``srv_name``, for an error message."""
        try:
            nodes = sorted(f"{ns.rstrip('/')}/{n}" for n, ns in
                           self.node.get_node_names_and_namespaces())
            return (f"(the graph shows {self.node.count_services(srv_name)} server(s), "
                    f"nodes {nodes})")
        except Exception as err:  # a diagnosis must not mask the error it explains
            return f"(graph unreadable: {type(err).__name__})"

    def _call_counted(self, client: Client, request, timeout_s: float,
                      attempt_s: float | None = None):
        """Call and wait for the answer; returns (answer, requests sent).

        ``attempt_s``: send the request again after this long without an answer (for
        idempotent requests only): a node restarted after a crash is announced before DDS drops
        the dead one, whose endpoints can still count as the server, so a first request can go
        to the dead process and be lost.

        The client waits for its service in slices of RENEW_CLIENT_S. Where a slice ends with
        the service unseen by this client (``wait_for_service`` false) while the graph lists a
        server, the request is sent anyway and waited for one slice: in about one CI run of ten
        a client that had already called the service (or one created right after another
        client of the same node) reported it unavailable for 30 s while the node answered its
        other services; Fast DDS's availability test also wants the graph's counts of request
        readers and reply writers to agree, and a request to a matched server is delivered
        regardless. A slice that ends without a server in the graph, or without an answer,
        makes the client afresh (new DDS endpoints). A non-idempotent request can so be sent
        more than once, but only after an unanswered one; the count lets the caller check."""
        deadline = time.monotonic() + timeout_s
        sent = 0
        while True:
            ready = client.wait_for_service(
                timeout_sec=min(RENEW_CLIENT_S, max(0.05, deadline - time.monotonic())))
            if ready or self.node.count_services(client.srv_name) > 0:
                slice_end = deadline if ready else min(deadline,
                                                       time.monotonic() + RENEW_CLIENT_S)
                while True:
                    future = client.call_async(request)
                    sent += 1
                    t_give_up = slice_end if attempt_s is None else min(
                        slice_end, time.monotonic() + attempt_s)
                    while not future.done() and time.monotonic() < t_give_up:
                        if self.spin is not None:
                            self.spin(future, max(0.01, t_give_up - time.monotonic()))
                        else:
                            time.sleep(0.005)
                    if future.done():
                        return future.result(), sent
                    client.remove_pending_request(future)
                    if time.monotonic() >= slice_end:
                        break
                if time.monotonic() >= deadline:
                    raise LifecycleError(f"{client.srv_name} did not answer in {timeout_s:.0f} s "
                                         + self._graph(client.srv_name))
            elif time.monotonic() >= deadline:
                raise LifecycleError(f"{client.srv_name} not available after {timeout_s:.0f} s "
                                     + self._graph(client.srv_name))
            client = self._renew(client)

    def get_state(self, name: str, timeout_s: float = 10.0) -> str:
        """The node's current state label (``unconfigured``, ``inactive``, ``active``, ...);
        asked again every second until ``timeout_s`` (a read: safe to repeat)."""
        res = self._call(self._client(name, GetState, "get_state"), GetState.Request(),
                         timeout_s, attempt_s=1.0)
        return res.current_state.label

    def change_state(self, name: str, transition: str, timeout_s: float = 30.0) -> bool:
        """Request ``transition`` (a key of ``TRANSITIONS``); returns the node's success flag."""
        request = ChangeState.Request()
        request.transition.id = TRANSITIONS[transition][0]
        res, sent = self._call_counted(self._client(name, ChangeState, "change_state"), request,
                                       timeout_s)
        if not res.success and sent > 1:
            # an unanswered request may have been carried out: then the one answered was
            # refused because the node had already made the transition
            return self.get_state(name, timeout_s) == TRANSITIONS[transition][1]
        return bool(res.success)

    def transition(self, name: str, transition: str, timeout_s: float = 30.0) -> str:
        """``change_state`` and check with ``get_state`` that the node is in the transition's
        goal state; LifecycleError naming the node, the transition and the state it is in
        otherwise. Returns the state."""
        goal = TRANSITIONS[transition][1]
        ok = self.change_state(name, transition, timeout_s)
        state = self.get_state(name, timeout_s)
        if not ok or state != goal:
            raise LifecycleError(
                f"{name}: {transition} failed (the node is {state}, not {goal}); its log says "
                "why")
        return state

    def bring_up(self, names: Iterable[str], timeout_s: float = 60.0,
                 say: Callable[[str], None] | None = None) -> dict[str, str]:
        """Configure every node in ``names`` (those already inactive or active are left as they
        are), then activate each; returns {name: state}, all ``active``. Raises LifecycleError
        (naming the node) at the first transition that fails."""
        names = list(names)
        for step, needs in (("configure", UNCONFIGURED), ("activate", INACTIVE)):
            for name in names:
                if self.get_state(name, timeout_s) == needs:
                    self.transition(name, step, timeout_s)
                    if say is not None:
                        say(f"{name}: {step}d")
        states = {name: self.get_state(name, timeout_s) for name in names}
        bad = {n: s for n, s in states.items() if s != ACTIVE}
        if bad:
            raise LifecycleError(f"not active after bring-up: {bad}")
        return states

    def wind_down(self, names: Iterable[str], timeout_s: float = 5.0) -> dict[str, str]:
        """Deactivate every node in ``names`` that is active (best effort: a node that is gone
        or does not answer is reported, not raised); returns {name: state or the error}."""
        out = {}
        for name in names:
            try:
                state = self.get_state(name, timeout_s)
                if state == ACTIVE:
                    state = self.transition(name, "deactivate", timeout_s)
                out[name] = state
            except Exception as err:  # stopping anyway: say what happened
                out[name] = f"{type(err).__name__}: {err}"
        return out
