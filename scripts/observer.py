#!/usr/bin/env python3
"""A Zenoh peer that subscribes to the run's vehicle states and disturbance samples and does
nothing with them but count: what any observer of the control loop's messages costs the loop
(scripts/figures-ros2.sh compares it with the ROS 2 bridge). Joins `up` at ENDPOINT (retrying
until it listens) and runs SECS seconds.

usage: observer.py ENDPOINT SECS
"""

import signal
import sys
import time

import zenoh


def main():
    endpoint, secs = sys.argv[1], float(sys.argv[2])
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    count = [0]

    def seen(_sample):
        count[0] += 1

    end = time.monotonic() + secs
    while True:
        try:
            z = zenoh.open(conf)
            break
        except zenoh.ZError:
            if time.monotonic() > end:
                sys.exit(f"observer: nothing listens on {endpoint}")
            time.sleep(0.05)
    subs = [z.declare_subscriber(k, seen) for k in ("auvms/*/vehicle/state", "auvms/*/disturbance")]
    # Stopped early (SIGTERM) or not, it says how many samples it had.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    try:
        time.sleep(max(0.0, end - time.monotonic()))
    finally:
        print(f"observer: {count[0]} samples", file=sys.stderr, flush=True)
        del subs
        z.close()


if __name__ == "__main__":
    main()
