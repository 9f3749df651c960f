#!/usr/bin/env python3
"""The ascent estimator as a bus node, in Python (eclipse-zenoh 1.10.2): a drop-in
replacement for `ascent node estimator` (nodes/estimator/src/node.rs), written from the
documented wire format (msgs/WIRE.md).

Per sensor frame k, after `SessionControl::Start`:
1. frames k' < k that never arrived are coasted through;
2. the command held over [t_{k-1}, t_k] is the one the frame reports (throttle, alpha_rad);
3. the estimator runs, and ModelFactors then Estimate are published with the frame's time.
On `Stop` a final NodeStatus is published and the node exits.

Usage (the launcher appends these options to the launch file's command):
  estimator_node.py --session S --connect ENDPOINT [--config FILE] [--step-timeout-s X]
                    [--vehicle DIR] [--start-timeout-s X] [--realtime]
"""
import argparse
import collections
import json
import os
import sys
import threading
import time
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import zenoh  # noqa: E402

import ascent_wire as wire  # noqa: E402
from ascent_estimator import Estimator, Measurement, Settings  # noqa: E402
from ascent_model import Vehicle  # noqa: E402

SENDER = "estimator"
# Lockstep retransmission period, as ascent_msgs::bus::RESEND_AFTER.
RESEND_AFTER_S = 0.05


def log(msg):
    print(f"estimator(py): {msg}", file=sys.stderr, flush=True)


class Bus:
    """One ascent session on a Zenoh client session: typed publishers and subscribers."""

    def __init__(self, session_name, endpoints):
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps(endpoints))
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.z = zenoh.open(conf)
        self.prefix = f"ascent/{session_name}"
        # Every subscriber's callback notifies this; the main thread waits on it.
        self.cond = threading.Condition()

    def publisher(self, topic, cls):
        return Publisher(self, f"{self.prefix}/{topic}", cls)

    def subscriber(self, topic, cls):
        return Subscriber(self, f"{self.prefix}/{topic}", cls)

    def declare_alive(self, node):
        return self.z.liveliness().declare_token(f"{self.prefix}/alive/{node}")

    def wait(self, pred, deadline):
        """pred() under the lock until it returns non-None or the deadline passes (-> None)."""
        with self.cond:
            while True:
                r = pred()
                if r is not None:
                    return r
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self.cond.wait(remaining)


class Publisher:
    def __init__(self, bus, key, cls):
        self.key = key
        self.pub = bus.z.declare_publisher(
            key,
            encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema(wire.encoding_schema(cls)),
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
        )
        self.next_sequence = 1
        self.last = None

    def put(self, msg):
        msg.header.sequence = self.next_sequence
        payload = msg.encode()  # validates: an invalid message is not sent
        self.pub.put(payload)
        self.last = payload
        self.next_sequence += 1

    def put_again(self):
        """The last message once more, byte for byte (same sequence number): lockstep
        retransmission. False when nothing was sent yet."""
        if self.last is None:
            return False
        self.pub.put(self.last)
        return True


class Subscriber:
    """Decodes in Zenoh's callback thread; drops (and counts) samples the Rust side would."""

    def __init__(self, bus, key, cls):
        self.key, self.cls, self.cond = key, cls, bus.cond
        self.expected = zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema(wire.encoding_schema(cls))
        self.items = collections.deque()
        self.dropped = 0
        self.sub = bus.z.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample):
        try:
            if sample.kind != zenoh.SampleKind.PUT:
                raise wire.WireError("a delete sample carries no message")
            if sample.encoding != self.expected:
                raise wire.WireError(f"encoding {sample.encoding}, expected {self.expected}")
            msg = self.cls.decode(sample.payload.to_bytes())
        except Exception as e:  # noqa: BLE001 - every bad sample is counted and dropped
            with self.cond:
                self.dropped += 1
            log(f"dropped a bad sample on {sample.key_expr}: {e}")
            return
        with self.cond:
            self.items.append(msg)
            self.cond.notify_all()

    def pop(self):
        """The oldest message, or None (call with the bus lock held: inside Bus.wait)."""
        return self.items.popleft() if self.items else None


def load_settings(path):
    if path is None:
        return Settings()
    with open(path, "rb") as f:
        cfg = tomllib.load(f)
    try:
        return Settings.from_config(cfg)
    except (TypeError, ValueError) as e:
        raise SystemExit(f"{path}: {e}")


def run(args):
    settings = load_settings(args.config)
    vehicle = Vehicle(args.vehicle)
    est = Estimator(settings)
    bus = Bus(args.session, args.connect)
    estimates = bus.publisher("estimator/estimate", wire.Estimate)
    factors = bus.publisher("estimator/factors", wire.ModelFactors)
    health = bus.publisher(f"status/{SENDER}", wire.NodeStatus)
    sensors = bus.subscriber("plant/sensors", wire.Sensors)
    control = bus.subscriber("session/control", wire.SessionControl)
    alive = bus.declare_alive(SENDER)  # noqa: F841 - alive while the node runs
    log(f"session {args.session}: waiting for Start")

    first = bus.wait(control.pop, time.monotonic() + args.start_timeout_s)
    if first is None:
        raise RuntimeError(f"no Start for {SENDER} on {control.key} within {args.start_timeout_s} s")
    if first.action == wire.SESSION_STOP:
        log(f"stopped before the start: {first.reason}")
        bus.z.close()
        return
    t_start = time.monotonic()
    timeout = args.step_timeout_s
    last_u = None
    next_k = 0
    coasted = 0
    frames = 0

    def next_frame():
        # Control first (a Stop ends the run), then the next frame at or after next_k.
        while control.items:
            c = control.items.popleft()
            if c.action == wire.SESSION_STOP:
                return "stop"
        while sensors.items:
            s = sensors.items.popleft()
            if s.step >= next_k:
                return s
            # Lockstep: the plant sent the frame just answered again, so an answer may have
            # been lost (the Rust estimator's rule, README "Lockstep retransmission").
            if not args.realtime and s.step + 1 == next_k:
                return "again"
        return None

    resent = 0

    def send_again():
        nonlocal resent
        factors.put_again()
        if estimates.put_again():
            resent += 1

    while True:
        frame = bus.wait(next_frame, time.monotonic() + timeout)
        if frame is None:
            raise RuntimeError(f"no Sensors frame on plant/sensors for {timeout} s (expected step {next_k})")
        if frame == "stop":
            break
        if frame == "again":
            send_again()
            continue
        k = frame.step
        # The command held over [t_{k-1}, t_k], as the frame reports it; frames that never
        # arrived are coasted through with the last one known.
        u = None if k == 0 else (frame.throttle, frame.alpha_rad)
        for _ in range(next_k, k):
            est.update(vehicle, None, last_u if last_u is not None else u)
            coasted += 1
        last_u = u
        y = Measurement(frame.altitude_m, frame.velocity_mps, frame.mass_kg, frame.range_m,
                        frame.overload_x, frame.overload_y)
        out = est.update(vehicle, y, u)
        if out is not None:
            t = frame.header.sim_time_s
            f = out.factors
            factors.put(wire.ModelFactors(wire.Header(0, t, SENDER), f.thrust, f.drag, f.lift,
                                          out.rls_frames, out.converged))
            z = out.z
            status = wire.ESTIMATOR_STATUS["Coasting" if out.health == "coasting" else "Ok"]
            estimates.put(wire.Estimate(wire.Header(0, t, SENDER), k, z[0], z[1], z[2],
                                        out.range_m, out.mass_kg, z[3], z[4], status))
            frames += 1
        else:
            log(f"k={k}: no valid frame yet; nothing published")
        next_k = k + 1

    wall = time.monotonic() - t_start
    dropped = sensors.dropped + control.dropped
    health.put(wire.NodeStatus(wire.Header(0, 0.0, SENDER), SENDER, wire.NODE_STATE["Finished"],
                               dropped,
                               f"coasted through {coasted} missing frames" if coasted > 0 else ""))
    log(f"stopped after {frames} frames in {wall:.1f} s ({1e3 * wall / max(frames, 1):.2f} ms/frame), "
        f"{coasted} coasted, {dropped} dropped samples, {resent} estimates sent again")
    del alive
    bus.z.close()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--session", required=True)
    ap.add_argument("--connect", action="append", required=True)
    ap.add_argument("--config")
    ap.add_argument("--vehicle")
    ap.add_argument("--start-timeout-s", type=float, default=60.0)
    ap.add_argument("--step-timeout-s", type=float, default=30.0)
    ap.add_argument("--realtime", action="store_true")
    args, unknown = ap.parse_known_args(argv)
    if unknown:
        log(f"ignoring unknown options {unknown}")
    try:
        run(args)
    except Exception as e:  # noqa: BLE001 - the launcher reports the exit code and log
        log(f"error: {e}")
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
