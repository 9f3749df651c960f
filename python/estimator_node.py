#!/usr/bin/env python3
"""The ascent estimator as a bus node, in Python (eclipse-zenoh 1.10.2): a drop-in
replacement for `ascent node estimator` (nodes/estimator/src/node.rs), written from the
documented wire format (msgs/WIRE.md). The protocol (Start, lockstep retransmission, Stop,
the final status) is `ascent_node.py`'s; this file is the estimator's step.

Per sensor frame k, after `SessionControl::Start`:
1. frames k' < k that never arrived are coasted through;
2. the command held over [t_{k-1}, t_k] is the one the frame reports (throttle, alpha_rad);
3. the estimator runs, and ModelFactors then Estimate are published with the frame's time.
On `Stop` a final NodeStatus is published and the node exits.

Usage (the launcher appends these options to the launch file's command):
  estimator_node.py --session S --connect ENDPOINT [--config FILE] [--step-timeout-s X]
                    [--vehicle DIR] [--start-timeout-s X] [--realtime]
"""
import os
import sys
import tomllib

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import ascent_node  # noqa: E402
import ascent_wire as wire  # noqa: E402
from ascent_estimator import Estimator, Measurement, Settings  # noqa: E402
from ascent_model import Vehicle  # noqa: E402

SENDER = "estimator"


def load_settings(path):
    if path is None:
        return Settings()
    with open(path, "rb") as f:
        cfg = tomllib.load(f)
    try:
        return Settings.from_config(cfg)
    except (TypeError, ValueError) as e:
        raise SystemExit(f"{path}: {e}")


class EstimatorStep:
    """The estimator's answer to one sensor frame: ModelFactors, then Estimate."""

    def __init__(self, node, settings, vehicle):
        self.est, self.vehicle = Estimator(settings), vehicle
        self.factors = node.publisher("estimator/factors", wire.ModelFactors)
        self.estimates = node.publisher("estimator/estimate", wire.Estimate)
        self.last_u = None
        self.coasted = 0

    def __call__(self, frame, next_k):
        k = frame.step
        # The command held over [t_{k-1}, t_k], as the frame reports it; frames that never
        # arrived are coasted through with the last one known.
        u = None if k == 0 else (frame.throttle, frame.alpha_rad)
        for _ in range(next_k, k):
            self.est.update(self.vehicle, None, self.last_u if self.last_u is not None else u)
            self.coasted += 1
        self.last_u = u
        y = Measurement(frame.altitude_m, frame.velocity_mps, frame.mass_kg, frame.range_m,
                        frame.overload_x, frame.overload_y)
        out = self.est.update(self.vehicle, y, u)
        if out is None:
            ascent_node.log(SENDER, f"k={k}: no valid frame yet; nothing published")
            return
        t, f, z = frame.header.sim_time_s, out.factors, out.z
        self.factors.put(wire.ModelFactors(wire.Header(0, t, SENDER), f.thrust, f.drag, f.lift,
                                           out.rls_frames, out.converged))
        status = wire.ESTIMATOR_STATUS["Coasting" if out.health == "coasting" else "Ok"]
        self.estimates.put(wire.Estimate(wire.Header(0, t, SENDER), k, z[0], z[1], z[2],
                                         out.range_m, out.mass_kg, z[3], z[4], status))

    def last_word(self):
        return f"coasted through {self.coasted} missing frames" if self.coasted > 0 else ""


def main(argv=None):
    args = ascent_node.parse_args(SENDER, __doc__, argv)
    try:
        settings, vehicle = load_settings(args.config), Vehicle(args.vehicle)
        node = ascent_node.Follower(SENDER, args, "plant/sensors", wire.Sensors)
        step = EstimatorStep(node, settings, vehicle)
        node.run(step, step.last_word)
    except Exception as e:  # noqa: BLE001 - the launcher reports the exit code and log
        ascent_node.log(SENDER, f"error: {e}")
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
