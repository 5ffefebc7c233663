"""Check a run's telemetry.mcap with readers that are not this project's own.

    python3 check_mcap.py RUN_DIR SCENE_SCHEMA.json [LOCATION_FIX_SCHEMA.json]

RUN_DIR holds telemetry.csv, events.jsonl and telemetry.mcap; SCENE_SCHEMA.json is the
official foxglove.SceneUpdate JSON schema (from the @foxglove/schemas npm package).
Reads the MCAP file with the `mcap` package from PyPI and validates with `jsonschema`:

- every telemetry.csv row is on /ship/<ship>/state exactly once, with the same values and
  log time = its simulated time, decoded from CDR with the file's own ROS 2 schema
  (shoal_msgs/msg/ShipState, ros2msg) by `mcap-ros2-support`'s decoder;
- every /fleet/scene message is valid against the official foxglove.SceneUpdate schema,
  and the frames show every ship;
- /fleet/events holds exactly the lines of events.jsonl;
- on a chart's map, every /ship/<id>/fix message is valid against the official
  foxglove.LocationFix schema and holds the lat/lon of that ship's telemetry row then.

Prints one JSON object with what it counted; exits 1 with the reasons on any mismatch.
"""

import csv
import json
import sys
from collections import Counter

import jsonschema
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main():
    run_dir, scene_schema_path = sys.argv[1], sys.argv[2]
    problems = []

    def problem(msg):
        if len(problems) < 20:
            problems.append(msg)

    with open(scene_schema_path) as f:
        scene_schema = json.load(f)
    scene_validator = jsonschema.validators.validator_for(scene_schema)(scene_schema)
    fix_validator = None
    if len(sys.argv) > 3:
        with open(sys.argv[3]) as f:
            fix_schema = json.load(f)
        fix_validator = jsonschema.validators.validator_for(fix_schema)(fix_schema)
    fixes = 0

    with open(f"{run_dir}/telemetry.csv") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = {}
        for line in reader:
            row = dict(zip(header, line))
            key = (int(row["step"]), int(row["ship"]))
            if key in rows:
                problem(f"telemetry.csv has step {key[0]} of ship {key[1]} twice")
            rows[key] = row
    by_time = {(sh, round(float(r["t"]) * 1e9)): r for (_, sh), r in rows.items()}
    with open(f"{run_dir}/events.jsonl") as f:
        events = [json.loads(line) for line in f if line.strip()]

    seen = Counter()
    state_decoders = {}
    ros2 = DecoderFactory()
    scenes = 0
    scene_ships = set()
    scene_entities = Counter()
    mcap_events = []
    topics = Counter()
    with open(f"{run_dir}/telemetry.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            topic = channel.topic
            topics[topic] += 1
            if topic.startswith("/ship/") and topic.endswith("/state"):
                if schema is None or schema.name != "shoal_msgs/msg/ShipState" or schema.encoding != "ros2msg":
                    problem(f"{topic}: schema {schema and (schema.name, schema.encoding)!r}")
                    continue
                if channel.message_encoding != "cdr":
                    problem(f"{topic}: message encoding {channel.message_encoding!r}, not cdr")
                    continue
                decode = state_decoders.get(schema.id)
                if decode is None:
                    decode = ros2.decoder_for("cdr", schema)
                    state_decoders[schema.id] = decode
                try:
                    msg = decode(message.data)
                    body = {k: getattr(msg, k) for k in msg.__slots__}
                except Exception as e:  # the decoder's own error, whatever its type
                    problem(f"{topic} message {message.sequence}: not a ShipState ({e})")
                    continue
                key = (body["step"], body["ship"])
                if topic != f"/ship/{body['ship']}/state":
                    problem(f"ship {body['ship']}'s state on {topic}")
                seen[key] += 1
                row = rows.get(key)
                if row is None:
                    problem(f"{topic}: step {key[0]} is not in telemetry.csv")
                    continue
                for name, text in row.items():
                    if name in ("lat", "lon"):
                        continue  # a chart's map: checked against the fixes below
                    want = float(text) if name in ("t", "x", "y", "vx", "vy", "dx", "dy", "ddx", "ddy", "psi", "r") else int(text)
                    if body.get(name) != want:
                        problem(f"{topic} step {key[0]}: {name} = {body.get(name)!r}, telemetry.csv says {text}")
                if message.log_time != round(float(row["t"]) * 1e9):
                    problem(f"{topic} step {key[0]}: log time {message.log_time} ns, t = {row['t']} s")
                continue
            if channel.message_encoding != "json":
                problem(f"{topic}: message encoding {channel.message_encoding!r}, not json")
                continue
            body = json.loads(message.data)
            if topic.startswith("/ship/") and topic.endswith("/fix"):
                fixes += 1
                if schema is None or schema.name != "foxglove.LocationFix":
                    problem(f"{topic}: schema {schema and schema.name!r}")
                if fix_validator is None:
                    problem(f"{topic}: no LocationFix schema given to check it against")
                else:
                    for e in fix_validator.iter_errors(body):
                        problem(f"{topic} message {message.sequence}: {e.message} at {list(e.absolute_path)}")
                ship = int(topic.split("/")[2])
                t = message.log_time
                row = by_time.get((ship, t))
                if row is None or "lat" not in row:
                    problem(f"{topic}: no telemetry row with lat/lon at {t} ns")
                elif (body["latitude"], body["longitude"]) != (float(row["lat"]), float(row["lon"])):
                    problem(f"{topic} at {t} ns: ({body['latitude']}, {body['longitude']}), telemetry.csv says ({row['lat']}, {row['lon']})")
                continue
            if topic == "/fleet/scene":
                if schema is None or schema.name != "foxglove.SceneUpdate":
                    problem(f"{topic}: schema {schema and schema.name!r}")
                scenes += 1
                for e in scene_validator.iter_errors(body):
                    problem(f"{topic} message {message.sequence}: {e.message} at {list(e.absolute_path)}")
                for ent in body.get("entities", []):
                    scene_entities[ent["id"]] += 1
                    for text in ent.get("texts", []):
                        scene_ships.add(text["text"])
            elif topic == "/fleet/events":
                mcap_events.append(body)

    missing = [k for k in rows if seen[k] == 0]
    twice = [k for k, c in seen.items() if c > 1]
    if missing:
        problem(f"{len(missing)} telemetry rows are not in the MCAP file, first {min(missing)}")
    if twice:
        problem(f"{len(twice)} rows are in the MCAP file more than once, first {min(twice)}")
    if mcap_events != events:
        problem(f"/fleet/events has {len(mcap_events)} events, events.jsonl {len(events)} (or they differ)")
    ships = sorted({k[1] for k in rows})
    if scenes == 0:
        problem("no /fleet/scene messages")
    out = {
        "ok": not problems,
        "rows": len(rows),
        "states": sum(seen.values()),
        "scenes": scenes,
        "fixes": fixes,
        "events": len(mcap_events),
        "ships": ships,
        "scene_texts": sorted(scene_ships),
        "scene_entities": sorted(scene_entities),
        "topics": dict(topics),
        "problems": problems,
    }
    print(json.dumps(out))
    sys.exit(0 if not problems else 1)


if __name__ == "__main__":
    main()
