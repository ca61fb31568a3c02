"""One client process of ``bench_ingest.py``'s load generator (standard library only, so it starts fast).

Run by the benchmark as ``python benchmarks/ingest_client.py PORT PLAN_FILE``: it loads its requests
(a pickled list of (path, body, content type), the first ``warm_up`` of them not measured), sends the
warm-up ones on one keep-alive connection, prints ``ready``, waits for a line on standard input, sends the
rest one after another, and prints one JSON line: the latencies [s], the failures and its CPU time [s].
"""

from __future__ import annotations

import http.client
import json
import pickle
import sys
import time
from pathlib import Path


def main() -> None:
    port, plan_file = int(sys.argv[1]), Path(sys.argv[2])
    warm_up, plan = pickle.loads(plan_file.read_bytes())
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
    failures: list[str] = []

    def post(path: str, body: bytes, content_type: str) -> None:
        connection.request("POST", path, body=body, headers={"content-type": content_type})
        response = connection.getresponse()
        payload = response.read()
        if response.status != 201:
            failures.append(f"{response.status} {payload[:200]!r}")

    for item in plan[:warm_up]:
        post(*item)
    print("ready", flush=True)
    sys.stdin.readline()
    cpu = time.process_time()
    latencies = []
    for item in plan[warm_up:]:
        start = time.perf_counter()
        post(*item)
        latencies.append(time.perf_counter() - start)
    cpu = time.process_time() - cpu
    connection.close()
    print(json.dumps({"latencies": latencies, "failures": failures, "cpu_s": cpu}), flush=True)


if __name__ == "__main__":
    main()
