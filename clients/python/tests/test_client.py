"""The client package against a real server: the binary in $INTERCEPT_PLANNER_BIN (default: the
repository's target/debug/intercept-planner), started by the tests on free loopback ports.

    INTERCEPT_PLANNER_BIN=target/debug/intercept-planner python3 -m unittest discover -s clients/python/tests -v
"""

import math
import os
import pathlib
import socket
import subprocess
import tempfile
import time
import unittest

import grpc

from intercept_planner_client import Carrier, Client, Uav, field_violations, guidance_setup, pb, telemetry

ROOT = pathlib.Path(__file__).resolve().parents[3]
BINARY = os.environ.get("INTERCEPT_PLANNER_BIN", str(ROOT / "target" / "debug" / "intercept-planner"))

# The paper's case, stated in feet and feet per second; sent in metres, as the fields say.
FT = 0.3048
PAPER_CARRIER = Carrier(28.666 * FT, 32.569 * FT, vx_mps=45.0 * FT)
PAPER_UAV = Uav(0.0, 0.0, heading_rad=0.0, speed_mps=80.0 * FT)
PAPER_RANGE = math.hypot(28.666 * FT, 32.569 * FT)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """The server binary on a loopback port; `stop` drains it with SIGTERM."""

    def __init__(self, port: int, *extra: str):
        self.port = port
        self.process = subprocess.Popen([BINARY, "serve", "--listen", f"127.0.0.1:{port}",
                                         "--metrics-listen", "off", *extra])

    def stop(self) -> int:
        self.process.terminate()
        try:
            return self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


def fly(session, duration_s: float, uav: Uav, carrier: Carrier, on_step=None):
    """Flies the UAV on the session's commands at 10 Hz (exact arcs of the commanded turn rate);
    returns the commands."""
    x, y, psi = uav.x_m, uav.y_m, uav.heading_rad
    commands = []
    for k in range(int(duration_s / 0.1)):
        t = 0.1 * k
        c = Carrier(carrier.x_m + carrier.vx_mps * t, carrier.y_m + carrier.vy_mps * t, carrier.vx_mps, carrier.vy_mps)
        cmd = session.command(telemetry(t, Uav(x, y, psi, uav.speed_mps), c))
        commands.append(cmd)
        if cmd.phase in (pb.PHASE_CAPTURED, pb.PHASE_NO_INTERCEPT, pb.PHASE_REJECTED):
            break
        if on_step:
            on_step(k)
        w = cmd.turn_rate_radps
        if abs(w) < 1e-12:
            x += 0.1 * uav.speed_mps * math.cos(psi)
            y += 0.1 * uav.speed_mps * math.sin(psi)
        else:
            r = uav.speed_mps / w
            x += r * (math.sin(psi + 0.1 * w) - math.sin(psi))
            y -= r * (math.cos(psi + 0.1 * w) - math.cos(psi))
            psi += 0.1 * w
    return commands


class PlainServer(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = Server(free_port())
        cls.client = Client(f"127.0.0.1:{cls.server.port}", timeout_s=30)
        cls.client.wait_ready()

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        cls.server.stop()

    def test_health(self):
        self.assertTrue(self.client.health())
        self.assertTrue(self.client.health("intercept.v1.InterceptPlanner"))

    def test_plan_the_papers_case(self):
        # The exact optimum of notes section 10 at delta = 0.08: J = 1.0291181, t_f = 1.0209949.
        r = self.client.plan(PAPER_UAV, PAPER_CARRIER, min_turn_radius_m=0.08 * PAPER_RANGE, control_weight=3.5,
                             method=pb.METHOD_OPTIMAL, trajectory_samples=5)
        self.assertAlmostEqual(r.cost, 1.0291181, delta=1e-6)
        self.assertAlmostEqual(r.time_to_intercept_s, 1.0209949, delta=1e-6)
        self.assertTrue(r.captured)
        self.assertEqual(len(r.trajectory), 5)
        self.assertLessEqual(abs(r.trajectory[-1].range_m), 1e-6 * PAPER_RANGE)
        self.assertGreaterEqual(r.optimal.extremals_found, 1)

    def test_bad_input_names_the_fields(self):
        with self.assertRaises(grpc.RpcError) as e:
            self.client.plan_request(pb.PlanInterceptRequest())
        self.assertEqual(e.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertEqual([f for f, _ in field_violations(e.exception)], ["uav", "carrier", "limits"])
        with self.assertRaises(grpc.RpcError) as e:
            self.client.plan(Uav(0, 0, 0, speed_mps=-1), Carrier(100, 0), min_turn_radius_m=10, control_weight=1)
        self.assertIn("uav.speed_mps", [f for f, _ in field_violations(e.exception)])

    def test_no_intercept_is_failed_precondition(self):
        # A faster carrier moving away (Table I of the paper as printed).
        with self.assertRaises(grpc.RpcError) as e:
            self.client.plan(Uav(0, 0, 0, speed_mps=45 * FT), Carrier(28.666 * FT, 32.569 * FT, vx_mps=80 * FT),
                             min_turn_radius_m=0.02 * PAPER_RANGE, control_weight=3.5)
        self.assertEqual(e.exception.code(), grpc.StatusCode.FAILED_PRECONDITION)

    def test_simulate_to_capture(self):
        samples = list(self.client.simulate(Uav(0, 0, 2.0, 15.0), Carrier(400, -150, vx_mps=6),
                                            min_turn_radius_m=40, control_weight=2, hard_bound=True,
                                            capture_radius_m=2, sample_period_s=0.5))
        self.assertGreater(len(samples), 2)
        self.assertEqual(samples[-1].end, pb.SIMULATION_END_CAPTURED)
        self.assertTrue(all(s.end == pb.SIMULATION_END_UNSPECIFIED for s in samples[:-1]))
        self.assertLessEqual(samples[-1].range_m, 2.0)

    def test_guidance_as_a_generator(self):
        # Carrier dead ahead: theta* = 0, E = 1 / (15 - 5), K = sqrt(2 E v_u / beta) = sqrt(3), so
        # the SPT closed-loop control at heading 1 rad is -sqrt(3) sin(1/2).
        setup = guidance_setup(min_turn_radius_m=40, control_weight=1, law=pb.LAW_SPT_CLOSED_LOOP, hard_bound=True,
                               capture_radius_m=1)
        msgs = (telemetry(0.1 * k, Uav(0, 0, 1.0, 15), Carrier(300, 0, vx_mps=5)) for k in range(5))
        commands = list(self.client.guidance(setup, msgs, timeout_s=10))
        self.assertEqual(len(commands), 5)
        for c in commands:
            self.assertEqual(c.phase, pb.PHASE_ALIGNING)
            self.assertAlmostEqual(c.control, -math.sqrt(3.0) * math.sin(0.5), delta=1e-12)
        self.assertAlmostEqual(commands[0].time_to_go_s, 30.0, delta=1e-12)

    def test_commands_say_when_they_act_and_stale_telemetry_gets_a_hold(self):
        # Latency 0.2 s and an age limit of 1 s on the Unix clock: a message measured 5 s ago is
        # held; a fresh one acts 0.2 s after its measurement and stands until 1 s after it.
        setup = guidance_setup(min_turn_radius_m=40, control_weight=1, law=pb.LAW_SPT_CLOSED_LOOP, hard_bound=True,
                               capture_radius_m=1, actuation_latency_s=0.2, max_telemetry_age_s=1.0, unix_clock=True,
                               # A track of one message is not established: a closed-loop law
                               # steers at it by default; a stated limit (raised here) is taken.
                               carrier_estimation=pb.CarrierEstimation(position_sigma_m=2.0,
                                                                       max_velocity_sigma_mps=100.0))
        now = time.time()
        msgs = [telemetry(now - 5.0, Uav(0, 0, 1.0, 15), Carrier(300, 0, vx_mps=5)),
                telemetry(now, Uav(0, 0, 1.0, 15), Carrier(300, 0), carrier_velocity_measured=False)]
        held, fresh = list(self.client.guidance(setup, msgs, timeout_s=10))
        self.assertEqual(held.phase, pb.PHASE_HOLD)
        self.assertIn("max_telemetry_age_s", held.detail)
        self.assertEqual(fresh.phase, pb.PHASE_ALIGNING)
        self.assertAlmostEqual(fresh.valid_from_s, now + 0.2, delta=1e-6)
        self.assertAlmostEqual(fresh.valid_until_s, now + 1.0, delta=1e-6)
        self.assertTrue(fresh.HasField("carrier_estimate"))

    def test_proportional_navigation_turns_at_n_times_the_line_of_sight_rate(self):
        # Carrier 300 m dead ahead at 5 m/s, UAV heading 1 rad at 15 m/s: the line of sight turns
        # at (x y' - y x') / r^2 with x' = 5 - 15 cos 1, y' = -15 sin 1; N = 4, and c is the turn
        # rate over v_u / R_c = 15 / 40.
        setup = guidance_setup(min_turn_radius_m=40, control_weight=1, law=pb.LAW_PROPORTIONAL_NAVIGATION,
                               hard_bound=True, capture_radius_m=1, navigation_constant=4)
        commands = list(self.client.guidance(setup, [telemetry(0, Uav(0, 0, 1.0, 15), Carrier(300, 0, vx_mps=5))],
                                             timeout_s=10))
        x, y, xd, yd = 300.0, 0.0, 5 - 15 * math.cos(1.0), -15 * math.sin(1.0)
        los_rate = (x * yd - y * xd) / (x * x + y * y)
        self.assertAlmostEqual(commands[0].control, 4 * los_rate / (15 / 40), delta=1e-12)
        # N set with another law is refused, naming the field.
        bad = guidance_setup(min_turn_radius_m=40, control_weight=1, law=pb.LAW_SPT_CLOSED_LOOP, capture_radius_m=1,
                             navigation_constant=4)
        with self.assertRaises(grpc.RpcError) as e:
            list(self.client.guidance(bad, [], timeout_s=10))
        self.assertEqual(field_violations(e.exception),
                         [("setup.navigation_constant", "only with LAW_PROPORTIONAL_NAVIGATION")])

    def test_closed_loop_session_captures(self):
        setup = guidance_setup(min_turn_radius_m=40, control_weight=2, hard_bound=True, capture_radius_m=2)
        with self.client.session(setup) as session:
            commands = fly(session, 300, Uav(0, 0, 2.0, 15), Carrier(400, -150, vx_mps=6))
        self.assertEqual(commands[-1].phase, pb.PHASE_CAPTURED)
        self.assertEqual(session.reopened, 0)


class Failover(unittest.TestCase):
    def test_session_reopens_when_the_server_goes_away(self):
        # The server drains (SIGTERM: its stream ends with UNAVAILABLE) mid-flight and a new one
        # takes its port: the session sends the setup again and flies on to capture.
        port = free_port()
        server = Server(port)
        client = Client(f"127.0.0.1:{port}", timeout_s=30)
        client.wait_ready()
        replaced = []

        def replace(k):
            if k == 40:
                self.assertIn(server.stop(), (0, -15))
                replaced.append(Server(port))
                wait_serving(port)

        try:
            setup = guidance_setup(min_turn_radius_m=40, control_weight=2, hard_bound=True, capture_radius_m=2)
            with client.session(setup) as session:
                commands = fly(session, 300, Uav(0, 0, 2.0, 15), Carrier(400, -150, vx_mps=6), on_step=replace)
            self.assertEqual(commands[-1].phase, pb.PHASE_CAPTURED)
            self.assertEqual(session.reopened, 1)
            # A plan is retried over the same address too.
            r = client.plan(PAPER_UAV, PAPER_CARRIER, min_turn_radius_m=0.08 * PAPER_RANGE, control_weight=3.5)
            self.assertTrue(r.captured)
        finally:
            client.close()
            for s in replaced:
                s.stop()


def wait_serving(port: int, timeout_s: float = 30.0) -> None:
    t = time.monotonic()
    while time.monotonic() - t < timeout_s:
        try:
            with Client(f"127.0.0.1:{port}", timeout_s=1) as c:
                if c.health():
                    return
        except grpc.RpcError:
            time.sleep(0.05)
    raise TimeoutError(f"no server on port {port}")


class TlsWithToken(unittest.TestCase):
    def test_tls_and_bearer_token(self):
        # A self-signed certificate made here by openssl, and one token.
        d = tempfile.mkdtemp()
        cert, key, tokens = (os.path.join(d, n) for n in ("cert.pem", "key.pem", "tokens"))
        subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                        "-nodes", "-keyout", key, "-out", cert, "-days", "1", "-subj", "/CN=localhost",
                        "-addext", "subjectAltName=DNS:localhost"], check=True, capture_output=True)
        token = "python-client-token-0123456789"
        with open(tokens, "w") as f:
            f.write(token + "\n")
        port = free_port()
        server = Server(port, "--tls-cert", cert, "--tls-key", key, "--auth-tokens-file", tokens)
        root = pathlib.Path(cert).read_bytes()
        try:
            with Client(f"localhost:{port}", root_certificates=root, token=token) as c:
                c.wait_ready()
                r = c.plan(PAPER_UAV, PAPER_CARRIER, min_turn_radius_m=0.08 * PAPER_RANGE, control_weight=3.5)
                self.assertAlmostEqual(r.optimal.cost, 1.0291181, delta=1e-6)
                self.assertTrue(c.health())
            for wrong in (None, "not-the-token-at-all"):
                with Client(f"localhost:{port}", root_certificates=root, token=wrong) as c:
                    with self.assertRaises(grpc.RpcError) as e:
                        c.plan(PAPER_UAV, PAPER_CARRIER, min_turn_radius_m=0.08 * PAPER_RANGE, control_weight=3.5)
                    self.assertEqual(e.exception.code(), grpc.StatusCode.UNAUTHENTICATED)
                    # Health checks need no token.
                    self.assertTrue(c.health())
        finally:
            server.stop()


if __name__ == "__main__":
    unittest.main()
