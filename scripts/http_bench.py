#!/usr/bin/env python3
"""Per-request latency of POST /quadmesh over loopback, one request at a time (the issue's "meshing time per HTTP
request"): starts `quadmesh serve` on a free port, posts every case file in a directory --repeat times, prints the
median wall time per case (client side: request sent to answer read) with the algorithm the answer names, then the
median over the cases.

    scripts/http_bench.py [--bin target/release/quadmesh] [--repeat 3] [DIR=tests/data/shapes]
"""
import argparse
import glob
import http.client
import json
import os
import socket
import statistics
import subprocess
import sys
import time


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("dir", nargs="?", default="tests/data/shapes")
    ap.add_argument("--bin", default="target/release/quadmesh")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    srv = subprocess.Popen([a.bin, "serve", "--listen", f"127.0.0.1:{port}"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(100):
            try:
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=2)
                c.request("GET", "/readyz")
                if c.getresponse().status == 200:
                    break
            except OSError:
                time.sleep(0.1)
        meds = []
        print(f"{'case':22s} {'algorithm':10s} {'quads':>6s} {'median ms':>10s}")
        for f in sorted(glob.glob(os.path.join(a.dir, "*.json"))):
            if f.endswith(".meta.json"):
                continue
            body = open(f, "rb").read()
            times, algo, quads = [], "?", 0
            for _ in range(a.repeat):
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
                t0 = time.perf_counter()
                c.request("POST", "/quadmesh", body, {"Content-Type": "application/json"})
                r = c.getresponse()
                data = r.read()
                times.append((time.perf_counter() - t0) * 1e3)
                if r.status == 200:
                    j = json.loads(data)
                    algo = j["diagnostics"]["algorithm"]
                    quads = len(j["quads"])
                else:
                    algo = f"HTTP {r.status}"
            m = statistics.median(times)
            meds.append(m)
            print(f"{os.path.basename(f)[:-5]:22s} {algo:10s} {quads:6d} {m:10.1f}")
        print(f"median over {len(meds)} cases: {statistics.median(meds):.1f} ms per request")
    finally:
        srv.terminate()
        srv.wait(timeout=30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
