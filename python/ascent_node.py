"""The ascent node protocol in Python (msgs/PROTOCOL.md), for a node that answers one paced
input: the estimator answers `plant/sensors`. A node written with it is its step logic only
(`estimator_node.py` is the example):

    args = ascent_node.parse_args("estimator", __doc__)
    node = ascent_node.Follower("estimator", args, "plant/sensors", wire.Sensors)
    out = node.publisher("estimator/estimate", wire.Estimate)
    node.run(step)            # step(frame, next_k) -> None; it publishes with out.put(...)

What the module does for it (the same rules as the Rust nodes):
- connects as a Zenoh client to the launcher's router, declares the liveliness token
  `ascent/<session>/alive/<node>` and waits for `SessionControl::Start` on
  `session/control` (a `Stop` before it ends the node);
- hands the step each input at or after the next expected step, in order; in lockstep,
  an input repeated for the step just answered means the answer may have been lost, and
  every output is sent again byte for byte (same sequence numbers);
- counts and drops samples that do not decode, with the key and the reason in the log;
- ends on `Stop`, publishes its final `NodeStatus` (Finished, dropped samples, the step
  logic's last word) and closes; a missing input within `--step-timeout-s` is an error
  that names the key and the step it waited for.
"""
import argparse
import collections
import json
import sys
import threading
import time

import zenoh

import ascent_wire as wire

# Lockstep retransmission period, as ascent_msgs::bus::RESEND_AFTER.
RESEND_AFTER_S = 0.05


def log(node, msg):
    print(f"{node}(py): {msg}", file=sys.stderr, flush=True)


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
            log("bus", f"dropped a bad sample on {sample.key_expr}: {e}")
            return
        with self.cond:
            self.items.append(msg)
            self.cond.notify_all()

    def pop(self):
        """The oldest message, or None (call with the bus lock held: inside Bus.wait)."""
        return self.items.popleft() if self.items else None



def parse_args(node, description, argv=None):
    """The command line the launcher gives every node (msgs/PROTOCOL.md, "Arguments")."""
    ap = argparse.ArgumentParser(description=description,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--session", required=True)
    ap.add_argument("--connect", action="append", required=True)
    ap.add_argument("--config")
    ap.add_argument("--vehicle")
    ap.add_argument("--start-timeout-s", type=float, default=60.0)
    ap.add_argument("--step-timeout-s", type=float, default=30.0)
    ap.add_argument("--realtime", action="store_true")
    args, unknown = ap.parse_known_args(argv)
    if unknown:
        log(node, f"ignoring unknown options {unknown}")
    return args


class Follower:
    """A node that answers the paced input `topic` (messages with a `step`), step by step."""

    def __init__(self, node, args, topic, cls):
        self.node, self.args = node, args
        self.bus = Bus(args.session, args.connect)
        self.outputs = []
        self.health = self.bus.publisher(f"status/{node}", wire.NodeStatus)
        self.inputs = self.bus.subscriber(topic, cls)
        self.control = self.bus.subscriber("session/control", wire.SessionControl)
        self.resent = 0

    def publisher(self, topic, cls):
        """An output; in lockstep all of them are sent again, in the order made here."""
        p = self.bus.publisher(topic, cls)
        self.outputs.append(p)
        return p

    def _wait_for_start(self):
        log(self.node, f"session {self.args.session}: waiting for Start")
        deadline = time.monotonic() + self.args.start_timeout_s
        first = self.bus.wait(self.control.pop, deadline)
        if first is None:
            raise RuntimeError(f"no Start for {self.node} on {self.control.key} "
                               f"within {self.args.start_timeout_s} s")
        if first.action == wire.SESSION_STOP:
            log(self.node, f"stopped before the start: {first.reason}")
            return False
        return True

    def _next(self, next_k):
        # Control first (a Stop ends the run), then the next input at or after next_k.
        while self.control.items:
            if self.control.items.popleft().action == wire.SESSION_STOP:
                return "stop"
        while self.inputs.items:
            s = self.inputs.items.popleft()
            if s.step >= next_k:
                return s
            # Lockstep: the input just answered, sent again: the answer may have been lost.
            if not self.args.realtime and s.step + 1 == next_k:
                return "again"
        return None

    def _send_again(self):
        sent = [p.put_again() for p in self.outputs]
        if any(sent):
            self.resent += 1

    def run(self, step, last_error=lambda: ""):
        """Wait for Start, then step(input, next_k) for every input until Stop; then the
        final NodeStatus with last_error() (empty when all went well)."""
        alive = self.bus.declare_alive(self.node)  # noqa: F841 - alive while the node runs
        try:
            if not self._wait_for_start():
                return
            t_start, next_k, steps = time.monotonic(), 0, 0
            timeout = self.args.step_timeout_s
            while True:
                frame = self.bus.wait(lambda: self._next(next_k), time.monotonic() + timeout)
                if frame is None:
                    raise RuntimeError(f"no {self.inputs.cls.__name__} "
                                       f"on {self.inputs.key} for {timeout} s (expected step {next_k})")
                if frame == "stop":
                    break
                if frame == "again":
                    self._send_again()
                    continue
                step(frame, next_k)
                next_k = frame.step + 1
                steps += 1
            wall = time.monotonic() - t_start
            dropped = self.inputs.dropped + self.control.dropped
            self.health.put(wire.NodeStatus(wire.Header(0, 0.0, self.node), self.node,
                                            wire.NODE_STATE["Finished"], dropped, last_error()))
            log(self.node, f"stopped after {steps} steps in {wall:.1f} s "
                f"({1e3 * wall / max(steps, 1):.2f} ms/step), {dropped} dropped samples, "
                f"{self.resent} answers sent again")
        finally:
            del alive
            self.bus.z.close()
