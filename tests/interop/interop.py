"""Interop with a client we did not write: Python grpcio on the raw generated stubs (built from
proto/ by the client package in clients/python, which must be installed: .ci/run does).

Starts the server binary given as the first argument on a free loopback port, then plans the
paper case (free and held to a later capture), reads Table I's error details, runs a short
guidance stream, decides a small fleet (and a bad one), and checks health and
reflection (v1alpha, which grpcio-reflection speaks). TLS and tokens are the client package's
tests (clients/python/tests). Prints 'N passed, N failed'.
"""

import math
import socket
import subprocess
import sys
import traceback

import grpc
from intercept.v1 import intercept_pb2 as pb, intercept_pb2_grpc as rpc


# Metres in a foot: the paper states its case in feet; the fields are in metres.
FT = 0.3048


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main():
    binary = sys.argv[1]
    from grpc_health.v1 import health_pb2, health_pb2_grpc
    from grpc_status import rpc_status
    from google.rpc import error_details_pb2
    from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase

    port = free_port()
    server = subprocess.Popen([binary, "serve", "--listen", f"127.0.0.1:{port}", "--metrics-listen", "off"])
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    grpc.channel_ready_future(channel).result(timeout=30)
    stub = rpc.InterceptPlannerStub(channel)
    results = []

    def check(name, fn):
        try:
            fn()
            results.append((name, True))
            print(f"ok   {name}")
        except Exception:
            results.append((name, False))
            print(f"FAIL {name}")
            traceback.print_exc()

    def paper(delta, method):
        r0 = math.hypot(28.666 * FT, 32.569 * FT)
        return pb.PlanInterceptRequest(
            uav=pb.UavState(position_m=pb.Vec2(x=0, y=0), heading_rad=0, speed_mps=80 * FT),
            carrier=pb.CarrierState(position_m=pb.Vec2(x=28.666 * FT, y=32.569 * FT),
                                    velocity_mps=pb.Vec2(x=45 * FT, y=0)),
            limits=pb.UavLimits(min_turn_radius_m=delta * r0),
            control_weight=3.5, method=method, trajectory_samples=5)

    def plan_paper_case():
        r = stub.PlanIntercept(paper(0.08, pb.METHOD_OPTIMAL), timeout=10)
        assert abs(r.cost - 1.0291181) < 1e-6, r.cost
        assert abs(r.time_to_intercept_s - 1.0209949) < 1e-6
        assert r.method_used == pb.METHOD_OPTIMAL and len(r.trajectory) == 5
        # The certificate and the flight check's residuals travel with every exact plan.
        o = r.optimal
        assert o.solver == "extremal" and o.solver_kind == pb.SOLVER_KIND_EXTREMAL, o
        assert o.shape == pb.EXTREMAL_SHAPE_MONOTONE_TURN, o
        assert o.extremals_found >= 1 and o.boundary_residual <= 1e-6 and o.cost_error <= 1e-6, o
        assert 0 < o.lower_bound_cost <= o.cost and abs(r.trajectory[-1].range_m) <= 1e-6 * 43.3875 * FT
        r = stub.PlanIntercept(paper(0.08, pb.METHOD_SPT_OPEN_LOOP), timeout=10)
        assert abs(r.cost - 1.052683) < 1e-6 and abs(r.miss_distance_m - 2.263 * FT) < 1e-3 * FT

    def table_one_error_details():
        req = paper(0.02, pb.METHOD_AUTO)
        req.uav.speed_mps, req.carrier.velocity_mps.x = 45 * FT, 80 * FT
        try:
            stub.PlanIntercept(req, timeout=10)
            raise AssertionError("expected FAILED_PRECONDITION")
        except grpc.RpcError as e:
            assert e.code() == grpc.StatusCode.FAILED_PRECONDITION, e.code()
            status = rpc_status.from_call(e)
            info = error_details_pb2.ErrorInfo()
            assert status.details[0].Unpack(info)
            assert info.reason == "INTERCEPT_INFEASIBLE" and info.metadata["cause"] == "CARRIER_FASTER_MOVING_AWAY"
        try:
            stub.PlanIntercept(pb.PlanInterceptRequest(), timeout=10)
            raise AssertionError("expected INVALID_ARGUMENT")
        except grpc.RpcError as e:
            assert e.code() == grpc.StatusCode.INVALID_ARGUMENT
            bad = error_details_pb2.BadRequest()
            assert rpc_status.from_call(e).details[0].Unpack(bad)
            assert [v.field for v in bad.field_violations] == ["uav", "carrier", "limits"]

    def guidance_stream():
        def requests():
            yield pb.GuidanceRequest(setup=pb.GuidanceSetup(
                limits=pb.UavLimits(min_turn_radius_m=40), control_weight=1, hard_control_bound=True,
                law=pb.LAW_SPT_CLOSED_LOOP, capture_radius_m=1))
            for k in range(5):
                yield pb.GuidanceRequest(telemetry=pb.Telemetry(
                    time_s=0.1 * k,
                    uav=pb.UavState(position_m=pb.Vec2(x=0, y=0), heading_rad=1.0, speed_mps=15),
                    carrier=pb.CarrierState(position_m=pb.Vec2(x=300, y=0), velocity_mps=pb.Vec2(x=5, y=0))))
            yield pb.GuidanceRequest(telemetry=pb.Telemetry(time_s=float("nan")))
        replies = list(stub.StreamGuidance(requests(), timeout=10))
        assert len(replies) == 6, len(replies)
        # Carrier dead ahead: theta* = 0, E = 1 / (15 - 5), K = sqrt(2 E v_u / beta) = sqrt(3).
        expected = -math.sqrt(3.0) * math.sin(0.5)
        assert all(r.phase == pb.PHASE_ALIGNING and abs(r.control - expected) < 1e-12 for r in replies[:5])
        assert abs(replies[0].time_to_go_s - 30.0) < 1e-12
        assert replies[5].phase == pb.PHASE_REJECTED and "time_s" in replies[5].detail

    def plan_fleet():
        def uav(i, x, y, heading):
            return pb.FleetUav(id=f"u{i}", state=pb.UavState(position_m=pb.Vec2(x=x, y=y), heading_rad=heading,
                                                             speed_mps=20), limits=pb.UavLimits(min_turn_radius_m=50),
                               control_weight=1.0, hard_control_bound=True)
        req = pb.PlanFleetRequest(
            uavs=[uav(0, -1500, 0, 0), uav(1, -1200, 400, 0.5), uav(2, 0, -2000, 1.6)],
            carriers=[pb.FleetCarrier(id="c0", state=pb.CarrierState(position_m=pb.Vec2(x=0, y=0),
                                                                     velocity_mps=pb.Vec2(x=5, y=0)),
                                      landing_slots=2, min_separation_s=60)],
            objective=pb.FLEET_OBJECTIVE_SUM_OF_COSTS)
        r = stub.PlanFleet(req, timeout=30)
        # Two slots for three UAVs: two land, 60 s apart at least; the third finds no slot.
        assert len(r.landings) == 2 and len(r.unassigned) == 1, r
        assert r.unassigned[0].code == "NO_SLOT_LEFT", r.unassigned
        a, b = sorted(r.landings, key=lambda l: l.slot)
        assert b.capture_time_s >= a.capture_time_s + 60 - 1e-6, (a.capture_time_s, b.capture_time_s)
        assert b.plan.HasField("held_capture_time_s") and b.plan.delay_cost_rate > 0, b.plan
        assert r.objective_value >= r.lower_bound > 0 and 0 <= r.gap < 1
        # The landing pairs are planned; the third UAV's only if the assignment needed it (its
        # carrier, slower than it, proves it could land without a plan).
        assert 2 <= r.pairs_planned <= 3 and r.pairs_feasible == r.pairs_planned, r
        req.uavs[1].id = "u0"
        try:
            stub.PlanFleet(req, timeout=30)
            raise AssertionError("expected INVALID_ARGUMENT")
        except grpc.RpcError as e:
            assert e.code() == grpc.StatusCode.INVALID_ARGUMENT
            bad = error_details_pb2.BadRequest()
            assert rpc_status.from_call(e).details[0].Unpack(bad)
            assert [v.field for v in bad.field_violations] == ["uavs[1].id"], bad

    def earliest_capture_time():
        free = stub.PlanIntercept(paper(0.08, pb.METHOD_AUTO), timeout=10)
        req = paper(0.08, pb.METHOD_AUTO)
        req.earliest_capture_time_s = 2 * free.time_to_intercept_s
        r = stub.PlanIntercept(req, timeout=10)
        assert abs(r.time_to_intercept_s - req.earliest_capture_time_s) < 1e-9 * r.time_to_intercept_s
        assert r.optimal.held_capture_time_s == req.earliest_capture_time_s and r.cost > free.cost

    def health():
        h = health_pb2_grpc.HealthStub(channel)
        for service in ("", "intercept.v1.InterceptPlanner"):
            r = h.Check(health_pb2.HealthCheckRequest(service=service), timeout=5)
            assert r.status == health_pb2.HealthCheckResponse.SERVING

    def reflection():
        db = ProtoReflectionDescriptorDatabase(channel)
        services = db.get_services()
        assert "intercept.v1.InterceptPlanner" in services, services
        fd = db.FindFileContainingSymbol("intercept.v1.InterceptPlanner")
        assert fd.package == "intercept.v1"

    for name, fn in [("plan_paper_case", plan_paper_case), ("table_one_error_details", table_one_error_details),
                     ("guidance_stream", guidance_stream), ("plan_fleet", plan_fleet),
                     ("earliest_capture_time", earliest_capture_time), ("health", health),
                     ("reflection", reflection)]:
        check(name, fn)
    channel.close()
    server.terminate()
    try:
        server.wait(timeout=15)
    except subprocess.TimeoutExpired:
        server.kill()
    passed = sum(ok for _, ok in results)
    failed = len(results) - passed
    print(f"interop: {passed} passed, {failed} failed")
    sys.exit(1 if failed or server.returncode not in (0, -15) else 0)


if __name__ == "__main__":
    main()
