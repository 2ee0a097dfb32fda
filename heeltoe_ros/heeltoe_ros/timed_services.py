"""Services whose callbacks can ask when DDS received their request, and the executors that
note it.

rclpy hands a service callback the request only; the reception stamp of rmw's service info
(ns, system clock) stays in the executor's take path.  The executors here
(``SingleThreadedTimingExecutor``, ``MultiThreadedTimingExecutor``: what ``node_main`` spins
every node with) note it for each request a ``ReceptionTimedService`` takes.  The service's
``handle`` stays rclpy's own object: the wait set is a C++ function that accepts only that
type, and a Python stand-in reaches it through pybind11's conduit, which runs Python code
that a Ctrl-C arriving at that moment interrupts, and pybind11 then swallows the
KeyboardInterrupt and raises a TypeError instead (the node exited 1 on a clean stop).
"""

from __future__ import annotations

from typing import Any

from rclpy.executors import Executor, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.service import Service


class ReceptionTimedService(Service):
    """A Service whose callback can ask when its request arrived (``received_ns``) and can
    leave a response unsent (``unanswered``).  Reception times are noted by the timing
    executors only (0 under any other executor)."""

    received: dict[int, int]
    """Reception stamp (ns since the epoch) by id of each taken request not yet asked about."""
    unanswered: set[int]
    """ids of responses not to send: their clients have gone."""

    @classmethod
    def adopt(cls, service: Service) -> ReceptionTimedService:
        """``service`` (as ``Node.create_service`` made it), made a ReceptionTimedService in place."""
        service.__class__ = cls
        timed: ReceptionTimedService = service  # its class is cls now
        timed.received, timed.unanswered = {}, set()
        return timed

    def send_response(self, response, header) -> None:
        if id(response) in self.unanswered:
            self.unanswered.discard(id(response))
            return
        super().send_response(response, header)

    def received_ns(self, request) -> int:
        """Reception time of ``request`` (ns since the epoch), 0 if unknown; forgets it."""
        return self.received.pop(id(request), 0)


class _ReceptionNotingHandle:
    """A ReceptionTimedService's rcl handle as the executor's take path uses it (in Python
    only): taking a request also notes its reception stamp."""

    def __init__(self, service: ReceptionTimedService) -> None:
        self._handle, self._received = service.handle, service.received

    def __enter__(self) -> Any:
        return self._handle.__enter__()

    def __exit__(self, *exc_info: object) -> Any:
        return self._handle.__exit__(*exc_info)

    def service_take_request(self, request_type: type) -> tuple[Any, Any]:
        request, header = self._handle.service_take_request(request_type)
        if header is not None:
            self._received[id(request)] = int(header.received_timestamp)
        return request, header


class _TakenService:
    """The view of a ReceptionTimedService handed to rclpy's take path: the service, whose
    ``handle`` notes reception stamps."""

    def __init__(self, service: ReceptionTimedService) -> None:
        self._service = service
        self.handle = _ReceptionNotingHandle(service)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._service, name)


class _ReceptionTiming(Executor):
    """Takes each ReceptionTimedService's request through a view that notes its reception."""

    def _take_service(self, srv):  # rclpy's private hook (untyped there)
        return super()._take_service(_TakenService(srv) if isinstance(srv, ReceptionTimedService) else srv)


class SingleThreadedTimingExecutor(_ReceptionTiming, SingleThreadedExecutor):
    """rclpy's SingleThreadedExecutor, noting ReceptionTimedService reception times."""


class MultiThreadedTimingExecutor(_ReceptionTiming, MultiThreadedExecutor):
    """rclpy's MultiThreadedExecutor, noting ReceptionTimedService reception times."""
