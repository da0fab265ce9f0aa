"""A typed Python client for the intercept-planner service (intercept.v1).

    from intercept_planner_client import Client, Uav, Carrier
    with Client("127.0.0.1:50051") as client:
        plan = client.plan(Uav(0, 0, heading_rad=0, speed_mps=20), Carrier(1000, 0, vx_mps=5),
                           min_turn_radius_m=50, control_weight=1)
        print(plan.cost, plan.time_to_intercept_s, plan.captured)

The generated messages are `intercept_planner_client.pb` (and the stub module `.rpc`); every
helper returns them unchanged, so no field of the reply is lost.
"""

from .client import (
    Carrier,
    Client,
    GuidanceSession,
    Uav,
    field_violations,
    guidance_setup,
    telemetry,
)
from .client import pb, rpc

__all__ = [
    "Carrier",
    "Client",
    "GuidanceSession",
    "Uav",
    "field_violations",
    "guidance_setup",
    "telemetry",
    "pb",
    "rpc",
]
