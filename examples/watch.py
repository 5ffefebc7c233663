#!/usr/bin/env python3
"""Watch a running shoal fleet over zenoh: print every ship's state as it arrives, and
optionally send the fleet a stop.

Needs the Python zenoh package of the same minor as the Rust crate:
    pip install eclipse-zenoh==1.10.2

Examples:
    python3 examples/watch.py --run thesis-4-case1
    python3 examples/watch.py --run thesis-4-case1 --count 50 --stop
    python3 examples/watch.py --run thesis-4-case1 --connect tls/127.0.0.1:7447 \
        --zenoh-config runs/case1/secrets/observer.json5

The wire format is documented in ARCHITECTURE.md: bincode 2 with fixed-width
little-endian integers inside an envelope (version u16, run string, sender u32,
step u64, time f64, body).
"""

import argparse
import json
import os
import struct
import sys
import threading
import time

import zenoh

VERSION = 7
COORDINATOR = 0
# ControlMsg variant indices (u32): Start, Stop, Frontier, Release.
STOP = 1


def decode_envelope(b: bytes):
    """Returns (run, sender, step, time, offset of the body) or raises ValueError."""
    if len(b) < 2 + 8:
        raise ValueError("too short")
    (version,) = struct.unpack_from("<H", b, 0)
    if version != VERSION:
        raise ValueError(f"protocol version {version}, expected {VERSION}")
    (run_len,) = struct.unpack_from("<Q", b, 2)
    if run_len > len(b):
        raise ValueError("bad run length")
    off = 10 + run_len
    run = b[10:off].decode("utf-8")
    sender, step, t = struct.unpack_from("<IQd", b, off)
    return run, sender, step, t, off + 4 + 8 + 8


MODES = ["normal", "degraded", "hold", "stopped"]


def decode_state(b: bytes):
    run, sender, step, t, off = decode_envelope(b)
    if len(b) != off + 10 * 8 + 2:
        raise ValueError("a state body is 10 f64, a mode byte and a leader-hops byte")
    x, y, vx, vy, dx, dy, ddx, ddy, psi, r, mode, hops = struct.unpack_from("<10dBB", b, off)
    if mode >= len(MODES):
        raise ValueError(f"bad mode {mode}")
    return dict(run=run, ship=sender, step=step, t=t, x=x, y=y, vx=vx, vy=vy, dx=dx, dy=dy,
                psi=psi, r=r, mode=MODES[mode], leader_hops=None if hops == 255 else hops)


def encode_stop(run: str, at_step: int) -> bytes:
    r = run.encode("utf-8")
    header = struct.pack("<HQ", VERSION, len(r)) + r + struct.pack("<IQd", COORDINATOR, 0, 0.0)
    return header + struct.pack("<IQ", STOP, at_step)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447", help="zenoh endpoint of the coordinator")
    ap.add_argument("--prefix", default="shoal")
    ap.add_argument("--run", required=True, help="run id (the scenario name by default)")
    ap.add_argument("--count", type=int, default=0, help="exit after this many states (0: never)")
    ap.add_argument("--stop", action="store_true", help="send the fleet a stop (after --count states, or at once)")
    ap.add_argument("--timeout", type=float, default=0, help="give up after this many seconds (0: never)")
    ap.add_argument("--zenoh-config", help="a secure run: an identity from <out>/secrets "
                    "(observer.json5 to watch, coordinator.json5 to also --stop), with --connect tls/...")
    args = ap.parse_args()

    conf = zenoh.Config.from_file(args.zenoh_config) if args.zenoh_config else zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "10000")
    session = zenoh.open(conf)

    seen = 0
    last_step = 0
    bad = 0
    done = threading.Event()
    lock = threading.Lock()

    def on_state(sample):
        nonlocal seen, last_step, bad
        if done.is_set():
            return  # counted enough: keep the callback cheap while stopping
        try:
            s = decode_state(sample.payload.to_bytes())
        except ValueError as e:
            with lock:
                bad += 1
            print(f"refused a message on {sample.key_expr}: {e}", file=sys.stderr)
            return
        if s["run"] != args.run:
            return
        with lock:
            seen += 1
            last_step = max(last_step, s["step"])
            print(
                f"ship {s['ship']:>3} step {s['step']:>7} t {s['t']:9.2f}  "
                f"pos ({s['x']:9.2f}, {s['y']:9.2f})  vel ({s['vx']:6.2f}, {s['vy']:6.2f})  "
                f"dev ({s['dx']:7.2f}, {s['dy']:7.2f})  {s['mode']}",
            )
            if args.count and seen >= args.count:
                done.set()

    key = f"{args.prefix}/{args.run}/ship/*/state"
    sub = session.declare_subscriber(key, on_state)
    print(f"watching {key} on {args.connect}", file=sys.stderr, flush=True)
    started = time.monotonic()
    try:
        while not done.is_set() and not (args.stop and not args.count):
            if args.timeout and time.monotonic() - started > args.timeout:
                print("timed out", file=sys.stderr)
                return 2
            done.wait(0.1)
    except KeyboardInterrupt:
        pass
    if args.stop:
        session.put(
            f"{args.prefix}/{args.run}/control",
            encode_stop(args.run, last_step),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        print(f"sent stop to run {args.run}", file=sys.stderr, flush=True)
        time.sleep(0.2)
    sys.stdout.flush()
    try:
        sub.undeclare()
        session.close()
    except zenoh.ZError as e:
        # A subscriber slower than the fleet is disconnected by the router (a slow
        # destination must not hold the fleet back); closing then only times out.
        print(f"closing the session: {e}", file=sys.stderr)
    print(f"{seen} states, {bad} refused", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    # Do not wait for zenoh's background threads at interpreter exit.
    os._exit(code)
