#!/usr/bin/env python3
"""A predictor written in Python, joined to a running auvms system over Zenoh.

It subscribes to the newest disturbance sample of every step (auvms/<robot>/disturbance),
forecasts the following steps by linear extrapolation of the last two samples (damped), and
publishes the forecast on its own key, auvms/<robot>/forecast/<id>, in the documented JSON
format (`auvms schema` prints every type's JSON Schema). With each forecast it sends the model
that made it, a per-axis linear recursion (`recursion`), so that a planner that receives the
forecast late (this predictor on a topside host) runs the model on its own newest samples
instead of shifting the forecast (ARCHITECTURE.md, "Models over the tether"). It declares the liveliness token
auvms/<robot>/alive/predictor/<id>/<incarnation> (the incarnation of its headers: the planner
takes the stream's forecasts from that process only), so the planner can be switched to it:

    python3 examples/python_predictor.py --connect tcp/127.0.0.1:7447 --id python-lin
    cargo run --release -- switch --predictor python-lin

Needs the eclipse-zenoh package at the version of the Rust side: pip install eclipse-zenoh==1.10.2
"""

import argparse
import json
import os
import signal
import threading
import time

import zenoh

SCHEMA_VERSION = 5


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447", help="Zenoh endpoint to join")
    ap.add_argument("--robot", default="spir", help="robot id (key space auvms/<robot>/...)")
    ap.add_argument("--id", default="python-lin", help="predictor id: forecasts go to forecast/<id>")
    ap.add_argument("--steps", type=int, default=5, help="steps per forecast (>= the planner's horizon)")
    ap.add_argument("--damping", type=float, default=0.5, help="share of the last slope carried forward per step")
    ap.add_argument("--dt", type=float, default=0.05, help="control period, s")
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("listen/endpoints", json.dumps(["tcp/127.0.0.1:0"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)

    prefix = f"auvms/{args.robot}"
    publisher = session.declare_publisher(f"{prefix}/forecast/{args.id}")
    # Below 2**53, like every integer on the wire (a viewer reads it as a JavaScript number).
    incarnation = (time.time_ns() ^ (os.getpid() << 32)) & ((1 << 53) - 1)
    state = {"seq": 0, "prev": None, "last": None, "last_step": None, "last_forecast": None,
             "sample_step": None, "recursion": None}
    lock = threading.Lock()

    def forecast(k):
        last, prev = state["last"], state["prev"]
        rows = []
        if last is None:
            rows = [[0.0] * 6 for _ in range(args.steps)]
        else:
            slope = [0.0] * 6 if prev is None else [a - b for a, b in zip(last, prev)]
            value = list(last)
            for _ in range(args.steps):
                value = [v + args.damping * s for v, s in zip(value, slope)]
                slope = [args.damping * s for s in slope]
                rows.append(list(value))
        return rows

    def on_sample(sample):
        try:
            msg = json.loads(sample.payload.to_bytes())
            header = msg["header"]
            if header["schema"] != SCHEMA_VERSION:
                return
            k = header["k"]
        except (ValueError, KeyError, TypeError):
            return  # not ours to judge: drop it
        with lock:
            if state["last_step"] is not None and k < state["last_step"]:
                return
            if k != state["last_step"]:
                if msg.get("nu") is not None:
                    state["prev"], state["last"] = state["last"], msg["nu"]
                    state["sample_step"] = msg.get("sample_step")
                state["last_step"] = k
                state["last_forecast"] = forecast(k)
                # The damped extrapolation is the recursion y[s+1] = (1 + d) y[s] - d y[s-1]
                # on every axis: order 2, the coefficients axis after axis, and the step of
                # the newest sample it used.
                d = args.damping
                state["recursion"] = None
                if state["prev"] is not None and state["sample_step"] is not None:
                    state["recursion"] = {
                        "order": 2,
                        "coefficients": [1.0 + d, -d] * 6,
                        "fit_step": state["sample_step"],
                    }
            out = {
                "header": {
                    "schema": SCHEMA_VERSION,
                    "k": k,
                    "stamp": header["stamp"],  # {"sec", "nsec"}
                    "source": args.id,
                    "incarnation": incarnation,
                    "seq": state["seq"],
                },
                "model": "python-linear",
                "start_step": k,
                "dt_secs": args.dt,
                # One flat array, row after row: step i, axis j is steps[i * row_len + j].
                "row_len": 6,
                "steps": [x for row in state["last_forecast"] for x in row],
            }
            if state["recursion"] is not None:
                out["recursion"] = state["recursion"]
            state["seq"] += 1
            publisher.put(json.dumps(out))

    subscriber = session.declare_subscriber(f"{prefix}/disturbance", on_sample)
    token = session.liveliness().declare_token(f"{prefix}/alive/predictor/{args.id}/{incarnation}")

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(f"python predictor '{args.id}' on {prefix}/forecast/{args.id}", flush=True)
    stop.wait()
    token.undeclare()
    subscriber.undeclare()
    session.close()


if __name__ == "__main__":
    main()
