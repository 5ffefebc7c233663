"""A rogue zenoh client against a shoal fleet, for the security tests.

    python3 rogue.py --connect tls/127.0.0.1:7447 [--zenoh-config ship-2.json5]
                     --run RUN --leader 5 [--as-ship 2] --x 600 --y 430 --seconds 10

For --seconds it forges, 50 times a second, at the step after the newest it hears:
- leader states (sender = the leader, on the leader's key) at (x, y);
- a stop on the control key;
- with --as-ship S (credentials of ship S): states on S's own key claiming to be the
  leader (a sender that does not match the key), and states of S teleported to (x, y).

Prints one JSON object: whether the session opened, how many puts zenoh took (an access
control denial is silent to the sender), and the error if it could not connect.
"""

import argparse
import json
import os
import struct
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples"))
import watch  # noqa: E402  (the wire format: VERSION, envelope, stop)

import zenoh  # noqa: E402


def encode_state(run: str, sender: int, step: int, t: float, x: float, y: float) -> bytes:
    r = run.encode("utf-8")
    header = struct.pack("<HQ", watch.VERSION, len(r)) + r + struct.pack("<IQd", sender, step, t)
    # pos, vel, dev, dev_rate (8 f64), mode normal, leader hops 0.
    return header + struct.pack("<10dBB", x, y, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--zenoh-config")
    ap.add_argument("--prefix", default="shoal")
    ap.add_argument("--run", required=True)
    ap.add_argument("--leader", type=int, required=True)
    ap.add_argument("--as-ship", type=int)
    ap.add_argument("--x", type=float, required=True)
    ap.add_argument("--y", type=float, required=True)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--ca", help="trust this CA (the run's public ca.pem) without a certificate of its own")
    ap.add_argument("--count-forged", action="store_true",
                    help="forge nothing: listen to the leader's key and count states at (x, y)")
    args = ap.parse_args()

    conf = zenoh.Config.from_file(args.zenoh_config) if args.zenoh_config else zenoh.Config()
    if args.ca:
        conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(args.ca))
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "3000")
    conf.insert_json5("connect/exit_on_failure", "true")
    try:
        session = zenoh.open(conf)
    except Exception as e:  # zenoh raises its own error type
        print(json.dumps({"connected": False, "error": str(e)}))
        return 0

    base = f"{args.prefix}/{args.run}"
    if args.count_forged:
        seen = {"states": 0, "forged": 0}

        def on_leader(sample):
            try:
                s = watch.decode_state(sample.payload.to_bytes())
            except ValueError:
                return
            seen["states"] += 1
            if abs(s["x"] - args.x) < 1e-9 and abs(s["y"] - args.y) < 1e-9:
                seen["forged"] += 1

        sub = session.declare_subscriber(f"{base}/ship/{args.leader}/state", on_leader)
        time.sleep(args.seconds)
        sub.undeclare()
        session.close()
        print(json.dumps({"connected": True, **seen}))
        return 0
    # Forge the next step of whatever it can hear (with a ship's credentials, that ship's
    # in-neighbours), so that the forgeries compete with the real states.
    heard = {"step": 0, "states": 0}
    mine = set()  # zenoh hands a session its own puts too

    def on_state(sample):
        payload = sample.payload.to_bytes()
        if payload in mine:
            return
        try:
            s = watch.decode_state(payload)
        except ValueError:
            return
        heard["states"] += 1
        heard["step"] = max(heard["step"], s["step"])

    # One subscription per ship: access control lets a ship subscribe only to the keys of
    # its in-neighbours, never to a wildcard.
    subs = [
        session.declare_subscriber(f"{base}/ship/{j}/state", on_state)
        for j in range(1, args.leader + 1)
    ]
    puts = 0
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        step = heard["step"] + 1
        t = step * 0.05
        forged = [
            (f"{base}/ship/{args.leader}/state", encode_state(args.run, args.leader, step, t, args.x, args.y)),
            (f"{base}/control", watch.encode_stop(args.run, 0)),
        ]
        if args.as_ship:
            own = f"{base}/ship/{args.as_ship}/state"
            forged.append((own, encode_state(args.run, args.leader, step, t, args.x, args.y)))
            forged.append((own, encode_state(args.run, args.as_ship, step, t, args.x, args.y)))
        mine.clear()
        mine.update(p for _, p in forged)
        for key, payload in forged:
            session.put(key, payload)
            puts += 1
        time.sleep(0.02)
    for sub in subs:
        sub.undeclare()
    session.close()
    print(json.dumps({"connected": True, "puts": puts, "heard": heard["states"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
