"""The Python client as one more path of `cofinet-bench transport --python PYTHON`.

Reads commands on stdin, one a line, answers each with one line on stdout:
  load SRC TGT   raw little-endian f32 files (x y z a point): the clouds of the next requests -> "ok"
  go             one register() of them, timed here around the call ->
                 "rtt_us service_us engine_us tx ty tz"
Environment: COFINET_SERVICE_PREFIX and COFINET_IOX2_PREFIX name the bench's echo service.
"""

import sys
import time

import numpy as np

import cofinet_client as cc

client = cc.Client(timeout=10)
src = tgt = None
for line in sys.stdin:
    words = line.split()
    if words[0] == "load":
        src, tgt = (np.fromfile(p, dtype="<f4").reshape(-1, 3) for p in words[1:3])
        print("ok", flush=True)
    elif words[0] == "go":
        t = time.perf_counter_ns()
        r = client.register(src, tgt)
        rtt_us = (time.perf_counter_ns() - t) / 1e3
        tx, ty, tz = (float(v) for v in r.transform[:3, 3])
        print(f"{rtt_us} {r.timings['service']} {r.timings['total']} {tx!r} {ty!r} {tz!r}", flush=True)
