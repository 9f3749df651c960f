"""Read a JSON record written by `ascent record export` with the `mcap` package (PyPI) alone.

An independent check of the export: every message is decoded with `json`, its channel must
say `json` and its schema `jsonschema`, and its fields must be the schema's (every required
property present, none it does not list). Prints the channels, their message counts and the
true altitude's series on the plant's truth channel.

    python3 python/read_record.py runs/table3/record.foxglove.mcap [--json]

With --json the same is printed as one JSON document (for tests). Exits 1 on any message
that breaks these rules.
"""

import json
import sys

from mcap.reader import make_reader


def check_fields(topic, schema, value):
    props = set(schema.get("properties", {}))
    required = set(schema.get("required", []))
    keys = set(value)
    if not required <= keys:
        raise ValueError(f"{topic}: missing fields {sorted(required - keys)}")
    if not keys <= props:
        raise ValueError(f"{topic}: fields not in the schema {sorted(keys - props)}")


def read(path):
    channels = {}
    schemas = {}
    altitude = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding != "json":
                raise ValueError(f"{channel.topic}: encoding {channel.message_encoding!r}")
            if schema is None or schema.encoding != "jsonschema":
                raise ValueError(f"{channel.topic}: schema is not jsonschema")
            if schema.id not in schemas:
                schemas[schema.id] = json.loads(schema.data)
            value = json.loads(message.data)
            check_fields(channel.topic, schemas[schema.id], value)
            c = channels.setdefault(channel.topic, {"type": schema.name, "messages": 0})
            c["messages"] += 1
            if channel.topic.endswith("/plant/truth"):
                altitude.append((value["header"]["sim_time_s"], value["altitude_m"]))
    out = {"channels": channels, "messages": sum(c["messages"] for c in channels.values())}
    if altitude:
        out["truth_altitude_m"] = {
            "count": len(altitude),
            "first": {"t_s": altitude[0][0], "h_m": altitude[0][1]},
            "last": {"t_s": altitude[-1][0], "h_m": altitude[-1][1]},
            "max_m": max(h for _, h in altitude),
        }
    return out


def main(argv):
    args = [a for a in argv[1:] if a != "--json"]
    if len(args) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    try:
        out = read(args[0])
    except (ValueError, KeyError) as e:
        print(f"{args[0]}: {e}", file=sys.stderr)
        return 1
    if "--json" in argv:
        print(json.dumps(out, indent=1))
        return 0
    print(f"{args[0]}: {out['messages']} messages on {len(out['channels'])} channels")
    width = max((len(t) for t in out["channels"]), default=0)
    for topic, c in out["channels"].items():
        print(f"  {topic:<{width}}  {c['type']:<22} {c['messages']:>7}")
    h = out.get("truth_altitude_m")
    if h:
        print(
            f"  h on plant/truth: {h['count']} values, first {h['first']['h_m']:.1f} m "
            f"at {h['first']['t_s']:.2f} s, last {h['last']['h_m']:.1f} m at "
            f"{h['last']['t_s']:.2f} s, max {h['max_m']:.1f} m"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
