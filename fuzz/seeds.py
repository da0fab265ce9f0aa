"""Writes the fuzz targets' starting corpus: requests a user would send (the paper case, the
regression cases of issue 8, every method and law) encoded with stubs generated from proto/.

    python3 fuzz/seeds.py        # needs grpcio-tools (pip install grpcio-tools==1.86.0)

libFuzzer grows the corpus from these; `cargo fuzz cmin` keeps it small before a commit.
"""
import math
import pathlib
import sys
import tempfile

from grpc_tools import protoc

ROOT = pathlib.Path(__file__).resolve().parent.parent
OUT = pathlib.Path(tempfile.mkdtemp())
if protoc.main(["protoc", f"-I{ROOT / 'proto'}", f"--python_out={OUT}",
                str(ROOT / "proto/intercept/v1/intercept.proto")]) != 0:
    sys.exit("protoc failed")
sys.path.insert(0, str(OUT))
from intercept.v1 import intercept_pb2 as pb  # noqa: E402

# (uav x, y, heading, speed; carrier x, y, vx, vy; turn radius, beta, hard)
CASES = [
    (0, 0, 0.0, 20, 1000, 300, 12, 0, 40, 1.0, True),
    (0, 0, math.pi, 20, 1000, 0, 0, 0, 50, 1.0, False),
    (0, 0, 2.6, 20, 1000, 0, 0, 0, 300, 0.0, True),
    (0, 0, -2.739, 20, -766.39, -642.37, 29.49, 0, 24.72, 7.0, True),
    (0, 0, math.pi / 2, 20, 100, 0, 0, 0, 300, 0.5, True),
    (0, 0, 0.25, 85, -1400, -150, 105, 0, 0.14 * 1408, 4.0, False),
    (0, 0, 1.0, 20, 500, -400, 25, 5, 200, 3.0, True),
    (0, 0, 0.0, 20, 1e-3, 0, 0, 0, 1e-3, 1e-6, False),
]


def uav(c):
    return pb.UavState(position_m=pb.Vec2(x=c[0], y=c[1]), heading_rad=c[2], speed_mps=c[3])


def carrier(c, t=0.0):
    return pb.CarrierState(position_m=pb.Vec2(x=c[4] + c[6] * t, y=c[5] + c[7] * t),
                           velocity_mps=pb.Vec2(x=c[6], y=c[7]))


def write(target, name, data):
    d = ROOT / "fuzz/corpus" / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)


for i, c in enumerate(CASES):
    for method in range(4):
        req = pb.PlanInterceptRequest(
            uav=uav(c), carrier=carrier(c), limits=pb.UavLimits(min_turn_radius_m=c[8]),
            control_weight=c[9], hard_control_bound=c[10], method=method,
            capture_radius_m=5.0, trajectory_samples=16 if method == 3 else 0,
            compare_with_optimal=method == 1)
        write("plan_request", f"case{i}-method{method}", req.SerializeToString())
    for law in range(1, 5):
        setup = pb.GuidanceSetup(limits=pb.UavLimits(min_turn_radius_m=c[8]),
                                 control_weight=c[9] or 1.0, hard_control_bound=c[10],
                                 law=law, capture_radius_m=5.0)
        msgs = [setup.SerializeToString()]
        for k in range(6):
            t = 0.5 * k
            tel = pb.Telemetry(time_s=t, uav=uav(c), carrier=carrier(c, t))
            msgs.append(pb.GuidanceRequest(telemetry=tel).SerializeToString())
        msgs.append(pb.GuidanceRequest(setup=setup).SerializeToString())
        data = b"".join(bytes([len(m)]) + m for m in msgs if len(m) < 256)
        write("guidance_session", f"case{i}-law{law}", data)
print("corpus written under fuzz/corpus/")
