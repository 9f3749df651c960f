"""The ascent wire format (schema version 3), written from msgs/WIRE.md.

The messages the estimator node reads (Sensors, Command, SessionControl) and writes
(Estimate, ModelFactors, NodeStatus), plus the header, as bincode-2 "legacy" bytes:
fixed-width little-endian, no padding. Readers apply the rules of WIRE.md section 4
(version first, no trailing bytes, known enum tags, finite floats, mass > 0, ...);
writers refuse a message that would fail them, as the Rust publisher does.

Run as a script with a folder of golden vectors (msgs/golden) to check that every
message type handled here decodes and re-encodes each vector byte for byte.
"""
import math
import re
import struct
import sys
from dataclasses import dataclass, field

SCHEMA_VERSION = 3
MAX_MESSAGE_BYTES = 16 * 1024 * 1024
ENCODING_PREFIX = "application/octet-stream"

# Enum tags (WIRE.md, "Enums").
ESTIMATOR_STATUS = {"Ok": 0, "Initialising": 1, "Coasting": 2, "Fault": 3}
TRACKER_STATUS = {"Tracking": 0, "NoReference": 1, "StaleReference": 2, "Saturated": 3, "Fault": 4, "StaleEstimate": 5}
NODE_STATE = {"Starting": 0, "Running": 1, "Finished": 2, "Failed": 3}
SESSION_START, SESSION_STOP = 0, 1

_NAME = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class WireError(ValueError):
    """A payload that the Rust decoder would refuse too."""


def type_name(cls):
    return "ascent." + cls.__name__


def encoding_schema(cls):
    """The Zenoh encoding schema, `<TYPE_NAME>/<SCHEMA_VERSION>` (codec.rs)."""
    return f"{type_name(cls)}/{SCHEMA_VERSION}"


def encoding_string(cls):
    return f"{ENCODING_PREFIX};{encoding_schema(cls)}"


@dataclass
class Header:
    sequence: int = 0
    sim_time_s: float = 0.0
    sender: str = ""
    schema_version: int = SCHEMA_VERSION


class _Reader:
    def __init__(self, b, name):
        self.b, self.o, self.name = b, 0, name

    def take(self, fmt):
        fmt = "<" + fmt
        n = struct.calcsize(fmt)
        if self.o + n > len(self.b):
            raise WireError(f"{self.name}: truncated at byte {self.o} (need {n} more)")
        v = struct.unpack_from(fmt, self.b, self.o)
        self.o += n
        return v

    def one(self, fmt):
        return self.take(fmt)[0]

    def string(self, what):
        n = self.one("Q")
        if n > MAX_MESSAGE_BYTES or self.o + n > len(self.b):
            raise WireError(f"{self.name}: truncated string {what} ({n} bytes declared)")
        raw = bytes(self.b[self.o:self.o + n])
        self.o += n
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise WireError(f"{self.name}: {what} is not UTF-8: {e}") from None

    def boolean(self, what):
        v = self.one("B")
        if v not in (0, 1):
            raise WireError(f"{self.name}: {what} bool byte {v}")
        return v == 1

    def tag(self, what, n_variants):
        t = self.one("I")
        if t >= n_variants:
            raise WireError(f"{self.name}: unknown {what} tag {t}")
        return t

    def end(self):
        if self.o != len(self.b):
            raise WireError(f"{self.name}: {len(self.b) - self.o} trailing bytes")


def _string(s):
    e = s.encode("utf-8")
    return struct.pack("<Q", len(e)) + e


def _finite(name, **values):
    for k, v in values.items():
        if not math.isfinite(v):
            raise WireError(f"{name}: {k} is not finite ({v})")


def _read_header(r):
    if len(r.b) < 2:
        raise WireError(f"{r.name}: truncated before the schema version")
    version = struct.unpack_from("<H", r.b, 0)[0]
    if version != SCHEMA_VERSION:
        raise WireError(f"{r.name}: schema version {version}, expected {SCHEMA_VERSION}")
    _, seq, t = r.take("HQd")
    sender = r.string("header.sender")
    _finite(r.name, **{"header.sim_time_s": t})
    if t < 0:
        raise WireError(f"{r.name}: header.sim_time_s < 0 ({t})")
    return Header(seq, t, sender, version)


def _write_header(name, h):
    _finite(name, **{"header.sim_time_s": h.sim_time_s})
    if h.sim_time_s < 0:
        raise WireError(f"{name}: header.sim_time_s < 0")
    return struct.pack("<HQd", SCHEMA_VERSION, h.sequence, h.sim_time_s) + _string(h.sender)


def _start(cls, b):
    if len(b) > MAX_MESSAGE_BYTES:
        raise WireError(f"{cls.__name__}: {len(b)} bytes is over the 16 MiB limit")
    r = _Reader(b, cls.__name__)
    return r, _read_header(r)


@dataclass
class Sensors:
    header: Header
    step: int
    altitude_m: float
    velocity_mps: float
    mass_kg: float
    range_m: float
    overload_x: float
    overload_y: float
    throttle: float
    alpha_rad: float

    FMT = "Q8d"
    FLOATS = ("altitude_m", "velocity_mps", "mass_kg", "range_m", "overload_x", "overload_y",
              "throttle", "alpha_rad")

    @classmethod
    def decode(cls, b):
        r, h = _start(cls, b)
        m = cls(h, *r.take(cls.FMT))
        r.end()
        m.validate()
        return m

    def validate(self):
        _finite("Sensors", **{k: getattr(self, k) for k in self.FLOATS})
        if not self.mass_kg > 0:
            raise WireError(f"Sensors: mass_kg must be > 0 ({self.mass_kg})")

    def encode(self):
        self.validate()
        return _write_header("Sensors", self.header) + struct.pack(
            "<" + self.FMT, self.step, *(getattr(self, k) for k in self.FLOATS))


@dataclass
class Command:
    header: Header
    step: int
    throttle: float
    alpha_rad: float
    status: int

    @classmethod
    def decode(cls, b):
        r, h = _start(cls, b)
        step, throttle, alpha = r.take("Q2d")
        status = r.tag("TrackerStatus", len(TRACKER_STATUS))
        r.end()
        m = cls(h, step, throttle, alpha, status)
        m.validate()
        return m

    def validate(self):
        _finite("Command", throttle=self.throttle, alpha_rad=self.alpha_rad)

    def encode(self):
        self.validate()
        return _write_header("Command", self.header) + struct.pack(
            "<Q2dI", self.step, self.throttle, self.alpha_rad, self.status)


@dataclass
class Estimate:
    header: Header
    step: int
    altitude_m: float
    velocity_mps: float
    path_angle_rad: float
    range_m: float
    mass_kg: float
    disturbance_v_mps2: float
    disturbance_theta_mps2: float
    status: int

    FLOATS = ("altitude_m", "velocity_mps", "path_angle_rad", "range_m", "mass_kg",
              "disturbance_v_mps2", "disturbance_theta_mps2")

    @classmethod
    def decode(cls, b):
        r, h = _start(cls, b)
        v = r.take("Q7d")
        status = r.tag("EstimatorStatus", len(ESTIMATOR_STATUS))
        r.end()
        m = cls(h, *v, status)
        m.validate()
        return m

    def validate(self):
        _finite("Estimate", **{k: getattr(self, k) for k in self.FLOATS})
        if not self.mass_kg > 0:
            raise WireError(f"Estimate: mass_kg must be > 0 ({self.mass_kg})")

    def encode(self):
        self.validate()
        return _write_header("Estimate", self.header) + struct.pack(
            "<Q7dI", self.step, *(getattr(self, k) for k in self.FLOATS), self.status)


@dataclass
class ModelFactors:
    header: Header
    k_thrust: float
    k_drag: float
    k_lift: float
    observations: int
    converged: bool

    @classmethod
    def decode(cls, b):
        r, h = _start(cls, b)
        kt, kd, kl, n = r.take("3dQ")
        conv = r.boolean("converged")
        r.end()
        m = cls(h, kt, kd, kl, n, conv)
        m.validate()
        return m

    def validate(self):
        _finite("ModelFactors", k_thrust=self.k_thrust, k_drag=self.k_drag, k_lift=self.k_lift)

    def encode(self):
        self.validate()
        return _write_header("ModelFactors", self.header) + struct.pack(
            "<3dQB", self.k_thrust, self.k_drag, self.k_lift, self.observations,
            1 if self.converged else 0)


@dataclass
class SessionControl:
    header: Header
    action: int  # SESSION_START or SESSION_STOP
    reason: str = ""

    @classmethod
    def decode(cls, b):
        r, h = _start(cls, b)
        action = r.tag("SessionAction", 2)
        reason = r.string("reason") if action == SESSION_STOP else ""
        r.end()
        return cls(h, action, reason)

    def encode(self):
        out = _write_header("SessionControl", self.header) + struct.pack("<I", self.action)
        return out + (_string(self.reason) if self.action == SESSION_STOP else b"")


@dataclass
class NodeStatus:
    header: Header
    node: str
    state: int
    dropped_messages: int
    last_error: str = ""

    @classmethod
    def decode(cls, b):
        r, h = _start(cls, b)
        node = r.string("node")
        state = r.tag("NodeState", len(NODE_STATE))
        dropped = r.one("Q")
        err = r.string("last_error")
        r.end()
        m = cls(h, node, state, dropped, err)
        m.validate()
        return m

    def validate(self):
        if not _NAME.match(self.node):
            raise WireError(f"NodeStatus: node `{self.node}` is not a valid node name")

    def encode(self):
        self.validate()
        return (_write_header("NodeStatus", self.header) + _string(self.node)
                + struct.pack("<IQ", self.state, self.dropped_messages) + _string(self.last_error))


MESSAGES = {c.__name__: c for c in (Sensors, Command, Estimate, ModelFactors, SessionControl, NodeStatus)}


def check_golden(folder):
    """Decode and re-encode the golden vector of every type handled here."""
    import os
    for name, cls in MESSAGES.items():
        with open(os.path.join(folder, name + ".hex")) as f:
            b = bytes.fromhex(f.read())
        m = cls.decode(b)
        again = m.encode()
        if again != b:
            raise AssertionError(f"{name}: re-encoding differs\n{b.hex()}\n{again.hex()}")
        print(name, len(b), m)


if __name__ == "__main__":
    check_golden(sys.argv[1])
