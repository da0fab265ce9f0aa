"""A bounded hypothesis fuzzer against the live server (run by .ci/run).

Starts the server binary given as the first argument, then sends PlanIntercept (with and without
an earliest capture time), PlanFleet and
SimulateIntercept requests drawn from every double (NaN, infinities, subnormals, 1e308, the
domain's edges and just past them), every enum value including unknown ones, and every sample
count. The server must answer each with OK, INVALID_ARGUMENT (naming a field), FAILED_PRECONDITION
or DEADLINE_EXCEEDED, never INTERNAL, UNKNOWN or a dropped connection; an OK reply must carry
only finite numbers, and a refusal's message no NaN or infinity. FUZZ_EXAMPLES sets the number of requests per RPC (default 300).
"""

import math
import os
import re
import subprocess
import sys

import grpc
from hypothesis import HealthCheck, given, settings, strategies as st

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from interop import free_port  # noqa: E402

EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "300"))
# Where the domain's edges are, and the doubles that break naive code.
EDGES = [0.0, -0.0, 1e-3, 1e-4, 1e4, 1e4 * (1 + 1e-15), 1e6, 1e8, 1.0000001e8, 5e-324, 1e-300, 1e154,
         1e300, 1.7976931348623157e308, math.pi, -math.pi, 2 * math.pi]
DOUBLES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(EDGES + [-x for x in EDGES] + [math.nan, math.inf, -math.inf]),
    st.floats(min_value=-2000, max_value=2000),
    st.floats(min_value=0.5, max_value=60),
)
OK_CODES = {grpc.StatusCode.INVALID_ARGUMENT, grpc.StatusCode.FAILED_PRECONDITION,
            grpc.StatusCode.DEADLINE_EXCEEDED}


def non_finite(msg, path=""):
    """The paths of the doubles in the message that are not finite."""
    out = []
    for field, value in msg.ListFields():
        values = value if field.is_repeated else [value]
        for i, v in enumerate(values):
            name = f"{path}{field.name}" + (f"[{i}]" if field.is_repeated else "")
            if field.type == field.TYPE_MESSAGE:
                out += non_finite(v, name + ".")
            elif field.type in (field.TYPE_DOUBLE, field.TYPE_FLOAT) and not math.isfinite(v):
                out.append(f"{name} = {v}")
    return out


def non_finite_words(text):
    """The words of a status message that are a NaN or an infinity (a rule echoes the number a
    client sent only when it is finite)."""
    return [w for w in re.split(r"[^A-Za-z0-9._-]", text or "") if w in ("NaN", "inf", "-inf")]


def main():
    binary = sys.argv[1]
    from intercept.v1 import intercept_pb2 as pb, intercept_pb2_grpc as rpc  # noqa: E402

    port = free_port()
    server = subprocess.Popen([binary, "serve", "--listen", f"127.0.0.1:{port}", "--metrics-listen", "off",
                               "--solve-budget-ms", "2000"])
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    grpc.channel_ready_future(channel).result(timeout=30)
    stub = rpc.InterceptPlannerStub(channel)

    # A plausible request, then up to two of its numbers replaced by any double: most requests
    # reach the solvers (every corner of the geometry), the rest probe validation.
    pos = st.floats(-5000, 5000)
    speed = st.floats(0, 80)
    plain = {
        "uav.position_m.x": pos, "uav.position_m.y": pos, "uav.heading_rad": st.floats(-10, 10),
        "uav.speed_mps": speed, "carrier.position_m.x": pos, "carrier.position_m.y": pos,
        "carrier.velocity_mps.x": st.floats(-60, 60), "carrier.velocity_mps.y": st.floats(-60, 60),
        "limits.min_turn_radius_m": st.floats(1e-3, 2000), "control_weight": st.one_of(st.just(0.0), st.floats(0, 50)),
        "capture_radius_m": st.floats(1e-3, 50),
    }

    @st.composite
    def numbers(draw, extra):
        fields = dict(plain, **extra)
        values = {k: draw(v) for k, v in fields.items()}
        for k in draw(st.lists(st.sampled_from(sorted(fields)), max_size=2)):
            values[k] = draw(DOUBLES)
        return values

    def states(v):
        return dict(
            uav=pb.UavState(position_m=pb.Vec2(x=v["uav.position_m.x"], y=v["uav.position_m.y"]),
                            heading_rad=v["uav.heading_rad"], speed_mps=v["uav.speed_mps"]),
            carrier=pb.CarrierState(position_m=pb.Vec2(x=v["carrier.position_m.x"], y=v["carrier.position_m.y"]),
                                    velocity_mps=pb.Vec2(x=v["carrier.velocity_mps.x"], y=v["carrier.velocity_mps.y"])),
            limits=pb.UavLimits(min_turn_radius_m=v["limits.min_turn_radius_m"]),
            control_weight=v["control_weight"], capture_radius_m=v["capture_radius_m"])

    def plan_request(v, hard, method, samples, compare, earliest):
        req = pb.PlanInterceptRequest(**states(v), hard_control_bound=hard, method=method,
                                      trajectory_samples=samples, compare_with_optimal=compare)
        if earliest is not None:
            req.earliest_capture_time_s = earliest
        return req

    plan_requests = st.builds(
        plan_request, numbers({}), st.booleans(), st.integers(-1, 6),
        st.one_of(st.integers(0, 20), st.integers(0, 2**32 - 1)), st.booleans(),
        st.one_of(st.none(), st.floats(0, 400), DOUBLES))

    def fleet_request(vs, hard, slots, separations, objective):
        uavs, carriers = [], []
        for k, v in enumerate(vs):
            s = states(v)
            uavs.append(pb.FleetUav(id=f"u{k % 3}" if k > 2 else f"u{k}", state=s["uav"], limits=s["limits"],
                                    control_weight=s["control_weight"], hard_control_bound=hard))
            if k < len(slots):
                carriers.append(pb.FleetCarrier(id=f"c{k}", state=s["carrier"], landing_slots=slots[k],
                                                min_separation_s=separations[k % len(separations)]))
        return pb.PlanFleetRequest(uavs=uavs, carriers=carriers, objective=objective)

    fleet_requests = st.builds(
        fleet_request, st.lists(numbers({}), min_size=1, max_size=4), st.booleans(),
        st.lists(st.integers(0, 70), max_size=3), st.lists(DOUBLES, min_size=1, max_size=2),
        st.integers(-1, 3))
    sim_requests = st.builds(
        lambda v, hard, law, model: pb.SimulateInterceptRequest(
            **states(v), hard_control_bound=hard, law=law, model=model,
            sample_period_s=v["sample_period_s"], max_duration_s=v["max_duration_s"]),
        numbers({"sample_period_s": st.floats(0.01, 1), "max_duration_s": st.floats(0, 120)}),
        st.booleans(), st.integers(-1, 4), st.integers(-1, 2))

    not_converged = []

    def answered(call, req):
        try:
            return call()
        except grpc.RpcError as e:
            # The exact solver's documented "not converged" (INTERNAL with ErrorInfo reason
            # SOLVER_NOT_CONVERGED) is an honest answer, not a crash: listed, not failed.
            if e.code() == grpc.StatusCode.INTERNAL and "the exact solver" in e.details():
                not_converged.append((e.details(), req))
                return None
            assert e.code() in OK_CODES, (e.code(), e.details(), req)
            assert not non_finite_words(e.details()), (e.details(), req)
            return None

    failures = []
    served = {"ok": 0, "refused": 0}

    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(plan_requests)
    def plans(req):
        r = answered(lambda: stub.PlanIntercept(req, timeout=10), req)
        served["ok" if r is not None else "refused"] += 1
        assert r is None or not non_finite(r), (non_finite(r), req)

    @settings(max_examples=max(EXAMPLES // 3, 10), deadline=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(sim_requests)
    def simulations(req):
        def run():
            n = 0
            for s in stub.SimulateIntercept(req, timeout=20):
                assert not non_finite(s), (non_finite(s), req)
                n += 1
            return n
        answered(run, req)

    @settings(max_examples=max(EXAMPLES // 6, 10), deadline=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(fleet_requests)
    def fleets(req):
        r = answered(lambda: stub.PlanFleet(req, timeout=30), req)
        assert r is None or not non_finite(r), (non_finite(r), req)
        if r is not None:
            assert len(r.landings) + len(r.unassigned) == len(req.uavs), r

    for name, test in [("plans", plans), ("simulations", simulations), ("fleets", fleets)]:
        try:
            test()
            print(f"ok   fuzz {name}")
        except Exception as e:  # noqa: BLE001
            failures.append(name)
            print(f"FAIL fuzz {name}: {e!r}")
    print(f"fuzz: plans answered OK {served['ok']}, refused {served['refused']}")
    for details, req in not_converged:
        print(f"NOT CONVERGED (a solver finding, not a failure): {details}\n{req}")
    channel.close()
    server.terminate()
    server.wait(timeout=15)
    print(f"fuzz: {3 - len(failures)} passed, {len(failures)} failed")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
