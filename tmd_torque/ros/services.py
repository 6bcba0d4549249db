"""Services that answer every request: a deep request history and a draining handler.

rclpy's executor takes one request per service per turn of its wait loop; a burst of requests
(500 concurrent predict_torques, 50 concurrent load_scenario) then waits in the request history
while the node steps, publishes and computes, and with rclpy's default history (keep last 10)
most of it was overwritten before it was taken: never answered, never refused.
``serve_draining`` makes the service with a deep history (``qos.deep_service_qos``) and, after
each request the executor hands it, takes the requests already waiting (up to ``max_batch``)
and answers each at once (for at most ``max_batch_s`` per call, so that the node's timers
keep their rate) through ``drained(request, response)``: the node's cheap answer (a
"busy" refusal, or the budgeted handler itself, which refuses when its budget is spent). So a
burst costs one executor turn per ``max_batch`` requests and every request gets an answer.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable

from tmd_torque.ros.qos import SERVICE_DEPTH, deep_service_qos

#: most waiting requests one handler call answers besides its own
DRAIN_MAX = 100
#: longest time one handler call spends answering waiting requests (s): the node's timers and
#: subscriptions get their turn in between (the rest are answered in the next turns)
DRAIN_MAX_S = 0.005


def serve_draining(node, srv_type, name: str, callback, *,
                   drained: Callable | None = None, depth: int = SERVICE_DEPTH,
                   max_batch: int = DRAIN_MAX, max_batch_s: float = DRAIN_MAX_S,
                   callback_group=None):
    """``node.create_service`` with a ``depth``-deep history whose handler answers the waiting
    requests with ``drained(request, response)`` (default ``callback``, which must then be
    plain): after a plain ``callback``, before an ``async`` one (the requests waiting came
    after the one it goes on with, e.g. a load: ``drained`` answers them busy). Returns the
    service."""
    drained = drained or callback
    if inspect.iscoroutinefunction(drained):
        raise TypeError("drained must be a plain function (it answers at once)")
    holder = []

    def drain() -> int:
        srv, n = holder[0], 0
        t_end = time.monotonic() + max_batch_s
        for _ in range(max_batch):
            if time.monotonic() > t_end:
                break
            with srv.handle:
                taken = srv.handle.service_take_request(srv.srv_type.Request)
            if taken is None or taken[1] is None:
                break
            request, header = taken
            srv.send_response(drained(request, srv.srv_type.Response()), header)
            n += 1
        return n

    if inspect.iscoroutinefunction(callback):
        async def handler(request, response):
            drain()  # the waiting ones came after this one, which goes on
            return await callback(request, response)
    else:
        def handler(request, response):
            out = callback(request, response)
            drain()
            return out

    holder.append(node.create_service(srv_type, name, handler,
                                      qos_profile=deep_service_qos(depth),
                                      callback_group=callback_group))
    return holder[0]
