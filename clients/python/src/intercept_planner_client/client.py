"""The client: a channel (plaintext or TLS, optionally mutual), a bearer token on every call,
typed helpers for the three RPCs, and guidance as a generator or as a lock-step session."""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from typing import Iterable, Iterator, List, Optional, Sequence, Tuple

import grpc
from google.rpc import error_details_pb2
from grpc_status import rpc_status

from intercept.v1 import intercept_pb2 as pb
from intercept.v1 import intercept_pb2_grpc as rpc

# The codes after which an idempotent call (a plan) is worth sending again: the replica (or the
# balancer's upstream) is gone or going. Matched by code only, never by message text.
RETRYABLE = (grpc.StatusCode.UNAVAILABLE,)


@dataclass(frozen=True)
class Uav:
    """The UAV in the world frame: metres, radians from +x, metres per second."""

    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float

    def to_pb(self) -> pb.UavState:
        return pb.UavState(position_m=pb.Vec2(x=self.x_m, y=self.y_m), heading_rad=self.heading_rad,
                           speed_mps=self.speed_mps)


@dataclass(frozen=True)
class Carrier:
    """The carrier in the world frame: metres, and its (constant) velocity in metres per second."""

    x_m: float
    y_m: float
    vx_mps: float = 0.0
    vy_mps: float = 0.0

    def to_pb(self) -> pb.CarrierState:
        return pb.CarrierState(position_m=pb.Vec2(x=self.x_m, y=self.y_m),
                               velocity_mps=pb.Vec2(x=self.vx_mps, y=self.vy_mps))


def guidance_setup(*, min_turn_radius_m: float, control_weight: float, law: int = pb.LAW_OPTIMAL_FEEDBACK,
                   hard_bound: bool = False, capture_radius_m: float = 0.0,
                   navigation_constant: Optional[float] = None,
                   actuation_latency_s: Optional[float] = None,
                   max_telemetry_age_s: Optional[float] = None,
                   silence_timeout_s: Optional[float] = None,
                   unix_clock: bool = False,
                   carrier_estimation: Optional[pb.CarrierEstimation] = None) -> pb.GuidanceSetup:
    """A guidance stream's setup (the proto's defaults where not given; `navigation_constant`
    only with LAW_PROPORTIONAL_NAVIGATION; `unix_clock`: telemetry times are Unix seconds on a
    clock shared with the server, and ages are judged on it)."""
    setup = pb.GuidanceSetup(limits=pb.UavLimits(min_turn_radius_m=min_turn_radius_m), control_weight=control_weight,
                             hard_control_bound=hard_bound, law=law, capture_radius_m=capture_radius_m)
    for name, value in [("navigation_constant", navigation_constant), ("actuation_latency_s", actuation_latency_s),
                        ("max_telemetry_age_s", max_telemetry_age_s), ("silence_timeout_s", silence_timeout_s)]:
        if value is not None:
            setattr(setup, name, value)
    if unix_clock:
        setup.telemetry_clock = pb.TELEMETRY_CLOCK_UNIX
    if carrier_estimation is not None:
        setup.carrier_estimation.CopyFrom(carrier_estimation)
    return setup


def telemetry(time_s: float, uav: Uav, carrier: Carrier, *, carrier_velocity_measured: bool = True,
              actuation_latency_s: Optional[float] = None) -> pb.Telemetry:
    """One telemetry message; without a measured carrier velocity it is left unset (estimated by a
    session with carrier estimation)."""
    t = pb.Telemetry(time_s=time_s, uav=uav.to_pb(), carrier=carrier.to_pb())
    if not carrier_velocity_measured:
        t.carrier.ClearField("velocity_mps")
    if actuation_latency_s is not None:
        t.actuation_latency_s = actuation_latency_s
    return t


def field_violations(error: grpc.RpcError) -> List[Tuple[str, str]]:
    """The (field, rule) pairs of an INVALID_ARGUMENT's google.rpc.BadRequest detail."""
    status = rpc_status.from_call(error)
    out: List[Tuple[str, str]] = []
    for detail in status.details if status else []:
        bad = error_details_pb2.BadRequest()
        if detail.Unpack(bad):
            out.extend((v.field, v.description) for v in bad.field_violations)
    return out


class Client:
    """One channel to a server or a balancer in front of several.

    `root_certificates` (PEM) turns TLS on; with `certificate_chain` and `private_key` the client
    presents its own certificate (mutual TLS). `token` is sent as `authorization: Bearer ...` on
    every call. Plans are retried up to `attempts` times on UNAVAILABLE, 20 ms x k apart:
    planning is idempotent, and behind a balancer a retry reaches another replica. Streams are
    never retried here (a GuidanceSession re-opens itself; see there).
    """

    def __init__(self, target: str, *, root_certificates: Optional[bytes] = None,
                 certificate_chain: Optional[bytes] = None, private_key: Optional[bytes] = None,
                 token: Optional[str] = None, timeout_s: float = 30.0, attempts: int = 3,
                 options: Sequence[Tuple[str, object]] = ()):
        if attempts < 1:
            raise ValueError("attempts must be at least 1")
        if root_certificates is None and (certificate_chain or private_key):
            raise ValueError("a client certificate needs TLS: give root_certificates too")
        if root_certificates is not None:
            creds = grpc.ssl_channel_credentials(root_certificates=root_certificates, private_key=private_key,
                                                 certificate_chain=certificate_chain)
            self.channel = grpc.secure_channel(target, creds, options=list(options))
        else:
            self.channel = grpc.insecure_channel(target, options=list(options))
        self.stub = rpc.InterceptPlannerStub(self.channel)
        self.metadata = [("authorization", f"Bearer {token}")] if token else []
        self.timeout_s = timeout_s
        self.attempts = attempts

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.channel.close()

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        grpc.channel_ready_future(self.channel).result(timeout=timeout_s)

    def health(self, service: str = "") -> bool:
        """Whether grpc.health.v1 says SERVING (for `service`, or the server as a whole)."""
        from grpc_health.v1 import health_pb2, health_pb2_grpc

        r = health_pb2_grpc.HealthStub(self.channel).Check(health_pb2.HealthCheckRequest(service=service),
                                                            timeout=self.timeout_s)
        return r.status == health_pb2.HealthCheckResponse.SERVING

    # -- PlanIntercept (unary, idempotent) --

    def plan(self, uav: Uav, carrier: Carrier, *, min_turn_radius_m: float, control_weight: float,
             hard_bound: bool = False, method: int = pb.METHOD_AUTO, capture_radius_m: float = 0.0,
             trajectory_samples: int = 0, compare_with_optimal: bool = False,
             timeout_s: Optional[float] = None) -> pb.PlanInterceptResponse:
        """The plan for one UAV and one carrier. An impossible intercept is FAILED_PRECONDITION
        (grpc.RpcError), bad input INVALID_ARGUMENT with field violations (`field_violations`)."""
        request = pb.PlanInterceptRequest(
            uav=uav.to_pb(), carrier=carrier.to_pb(), limits=pb.UavLimits(min_turn_radius_m=min_turn_radius_m),
            control_weight=control_weight, hard_control_bound=hard_bound, method=method,
            capture_radius_m=capture_radius_m, trajectory_samples=trajectory_samples,
            compare_with_optimal=compare_with_optimal)
        return self.plan_request(request, timeout_s=timeout_s)

    def plan_request(self, request: pb.PlanInterceptRequest,
                     timeout_s: Optional[float] = None) -> pb.PlanInterceptResponse:
        """PlanIntercept with a request built by the caller, retried as `plan` is."""
        timeout = self.timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout
        for k in range(self.attempts):
            try:
                return self.stub.PlanIntercept(request, timeout=max(deadline - time.monotonic(), 0.0),
                                               metadata=self.metadata)
            except grpc.RpcError as e:
                if e.code() not in RETRYABLE or k + 1 == self.attempts or time.monotonic() >= deadline:
                    raise
                time.sleep(0.02 * (k + 1))
        raise AssertionError("unreachable")

    # -- SimulateIntercept (server streaming) --

    def simulate(self, uav: Uav, carrier: Carrier, *, min_turn_radius_m: float, control_weight: float,
                 law: int = pb.LAW_OPTIMAL_FEEDBACK, model: int = pb.MODEL_KINEMATIC, hard_bound: bool = False,
                 capture_radius_m: float = 0.0, sample_period_s: float = 0.1, max_duration_s: float = 0.0,
                 realtime: bool = False, navigation_constant: Optional[float] = None,
                 timeout_s: Optional[float] = None) -> Iterator[pb.SimulationSample]:
        """A closed-loop flight in the server's simulator, sample by sample; the last sample has
        `end` set."""
        request = pb.SimulateInterceptRequest(
            uav=uav.to_pb(), carrier=carrier.to_pb(), limits=pb.UavLimits(min_turn_radius_m=min_turn_radius_m),
            control_weight=control_weight, hard_control_bound=hard_bound, law=law,
            capture_radius_m=capture_radius_m, model=model, sample_period_s=sample_period_s,
            realtime=realtime, max_duration_s=max_duration_s)
        if navigation_constant is not None:
            request.navigation_constant = navigation_constant
        timeout = self.timeout_s if timeout_s is None else timeout_s
        yield from self.stub.SimulateIntercept(request, timeout=timeout, metadata=self.metadata)

    # -- StreamGuidance (bidirectional) --

    def guidance(self, setup: pb.GuidanceSetup, telemetry_messages: Iterable[pb.Telemetry],
                 timeout_s: Optional[float] = None) -> Iterator[pb.GuidanceCommand]:
        """One command per telemetry message, as a generator. The telemetry iterable is read by
        gRPC's own thread as the stream allows; for a closed loop, where each telemetry depends
        on the last command, use `session`."""

        def requests() -> Iterator[pb.GuidanceRequest]:
            yield pb.GuidanceRequest(setup=setup)
            for t in telemetry_messages:
                yield pb.GuidanceRequest(telemetry=t)

        yield from self.stub.StreamGuidance(requests(), timeout=timeout_s, metadata=self.metadata)

    def session(self, setup: pb.GuidanceSetup) -> "GuidanceSession":
        return GuidanceSession(self, setup)


_CLOSE = object()


class GuidanceSession:
    """Guidance in lock step: `command(telemetry)` sends one message and returns its command.

    When the stream breaks with UNAVAILABLE (the replica went away, or the balancer lost its
    upstream), the session opens a new stream, sends the setup again and then the same telemetry:
    guidance depends only on the setup and the latest telemetry, so any replica resumes it.
    `reopened` counts how often that happened.
    """

    def __init__(self, client: Client, setup: pb.GuidanceSetup):
        self.client = client
        self.setup = setup
        self.reopened = 0
        self._outbox: Optional[queue.Queue] = None
        self._replies: Optional[Iterator[pb.GuidanceCommand]] = None
        self._lock = threading.Lock()

    def __enter__(self) -> "GuidanceSession":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _open(self) -> None:
        outbox: queue.Queue = queue.Queue()
        outbox.put(pb.GuidanceRequest(setup=self.setup))

        def requests() -> Iterator[pb.GuidanceRequest]:
            while True:
                item = outbox.get()
                if item is _CLOSE:
                    return
                yield item

        self._outbox = outbox
        self._replies = self.client.stub.StreamGuidance(requests(), metadata=self.client.metadata)

    def command(self, t: pb.Telemetry) -> pb.GuidanceCommand:
        with self._lock:
            for attempt in range(2):
                if self._replies is None:
                    self._open()
                assert self._outbox is not None and self._replies is not None
                self._outbox.put(pb.GuidanceRequest(telemetry=t))
                try:
                    return next(self._replies)
                except StopIteration:
                    error: Optional[grpc.RpcError] = None
                except grpc.RpcError as e:
                    error = e
                self._outbox.put(_CLOSE)
                self._outbox, self._replies = None, None
                if attempt == 1 or (error is not None and error.code() not in RETRYABLE):
                    if error is not None:
                        raise error
                    raise RuntimeError("the guidance stream ended")
                self.reopened += 1
            raise AssertionError("unreachable")

    def close(self) -> None:
        with self._lock:
            if self._outbox is not None:
                self._outbox.put(_CLOSE)
            if self._replies is not None:
                self._replies.cancel()  # type: ignore[attr-defined]
            self._outbox, self._replies = None, None
