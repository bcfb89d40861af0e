#!/usr/bin/python3
"""Load benchmark of qmap-server (issue 6): C concurrent clients submit N small
jobs (decimated-knight by default) and poll each to completion. Prints jobs per
second, status-request latency p50/p99, failed and lost jobs (both must be 0)
and the server's peak resident memory.

By default it starts its own qmap-server on a free port with a fresh data
directory (so it can read the server's VmHWM from /proc); --url benchmarks a
running server instead (add --pid PID for its memory).

  tests/bench/qmap_load_bench.py --server build/server/qmap-server          # 500 jobs, 16 clients
  tests/bench/qmap_load_bench.py --server build/server/qmap-server --jobs 50

Standard library only."""
import argparse
import http.client
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_MODEL = os.path.join(HERE, "..", "data", "decimated-knight.off")
ENDED = ("succeeded", "failed", "cancelled")


def percentile(values, p):
    if not values:
        return float("nan")
    s = sorted(values)
    k = min(len(s) - 1, max(0, int(round(p / 100.0 * (len(s) - 1)))))
    return s[k]


def peak_rss_mb(pid):
    try:
        with open("/proc/%d/status" % pid) as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


class Client:
    """One keep-alive connection, reopened when the server closes it."""

    def __init__(self, host, port, headers):
        self.host, self.port, self.headers = host, port, headers
        self.conn = None

    def request(self, method, path, body=None):
        for attempt in range(3):
            try:
                if self.conn is None:
                    self.conn = http.client.HTTPConnection(self.host, self.port, timeout=120)
                self.conn.request(method, path, body=body, headers=self.headers)
                r = self.conn.getresponse()
                data = r.read()
                if r.getheader("Connection", "").lower() == "close":
                    self.conn.close()
                    self.conn = None
                return r.status, dict(r.getheaders()), data
            except (http.client.HTTPException, OSError):
                if self.conn:
                    self.conn.close()
                self.conn = None
                if attempt == 2:
                    raise
                time.sleep(0.1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--server", help="qmap-server binary to start (default: build/server/qmap-server)")
    ap.add_argument("--url", help="benchmark this running server instead of starting one")
    ap.add_argument("--pid", type=int, help="with --url: the server's pid, for its peak memory")
    ap.add_argument("--jobs", type=int, default=500)
    ap.add_argument("--clients", type=int, default=16)
    ap.add_argument("--model", default=DEFAULT_MODEL)
    ap.add_argument("--options", default="", help="query string of remesh options, e.g. target_vertices=2000")
    ap.add_argument("--poll-interval", type=float, default=0.05, help="seconds between status polls")
    ap.add_argument("--workers", type=int, help="--workers of the started server")
    ap.add_argument("--api-key", help="Authorization: Bearer KEY")
    args = ap.parse_args()

    proc = None
    tmp = None
    pid = args.pid
    if args.url:
        u = urllib.parse.urlparse(args.url)
        host, port = u.hostname, u.port or 80
    else:
        binary = args.server or os.path.join(HERE, "..", "..", "build", "server", "qmap-server")
        tmp = tempfile.TemporaryDirectory(prefix="qmap-load-")
        cmd = [binary, "--port", "0", "--data-dir", tmp.name, "--max-queued", str(args.jobs + 10)]
        if args.workers:
            cmd += ["--workers", str(args.workers)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        host, port = "127.0.0.1", None
        for line in proc.stderr:
            m = re.search(r"listening on http://([^:]+):(\d+)", line)
            if m:
                port = int(m.group(2))
                break
        if port is None:
            sys.exit("qmap-server did not start")
        threading.Thread(target=lambda: [None for _ in proc.stderr], daemon=True).start()
        pid = proc.pid

    with open(args.model, "rb") as f:
        mesh = f.read()
    headers = {"Content-Type": "application/octet-stream"}
    if args.api_key:
        headers["Authorization"] = "Bearer " + args.api_key
    path = "/v1/jobs" + ("?" + args.options if args.options else "")

    lock = threading.Lock()
    next_job = [0]
    accepted = []  # ids that got a 202
    status_latency = []
    outcome = {}  # id -> final status
    submit_errors = []
    retries = [0]

    def client():
        c = Client(host, port, dict(headers))
        while True:
            with lock:
                if next_job[0] >= args.jobs:
                    if c.conn:
                        c.conn.close()
                    return
                next_job[0] += 1
            job_id = None
            while job_id is None:
                try:
                    status, h, body = c.request("POST", path, mesh)
                except Exception as e:  # noqa: BLE001 - counted, not fatal
                    with lock:
                        submit_errors.append(repr(e))
                    break
                if status == 202:
                    job_id = json.loads(body)["id"]
                    with lock:
                        accepted.append(job_id)
                elif status in (429, 503):
                    with lock:
                        retries[0] += 1
                    time.sleep(float(h.get("Retry-After", "1")))
                else:
                    with lock:
                        submit_errors.append("%d %s" % (status, body[:200]))
                    break
            if job_id is None:
                continue
            while True:
                t0 = time.perf_counter()
                try:
                    status, _, body = c.request("GET", "/v1/jobs/" + job_id)
                except Exception:  # noqa: BLE001
                    time.sleep(args.poll_interval)
                    continue
                dt = time.perf_counter() - t0
                with lock:
                    status_latency.append(dt)
                if status != 200:
                    with lock:
                        outcome[job_id] = "http %d" % status
                    break
                j = json.loads(body)
                if j["status"] in ENDED:
                    with lock:
                        outcome[job_id] = j["status"]
                    break
                time.sleep(args.poll_interval)

    t_start = time.perf_counter()
    threads = [threading.Thread(target=client) for _ in range(args.clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - t_start

    # Lost: accepted but not in the server's listing, or no final state.
    c = Client(host, port, dict(headers))
    listed = set()
    cursor = ""
    while True:
        status, _, body = c.request("GET", "/v1/jobs?limit=100" + ("&cursor=" + cursor if cursor else ""))
        page = json.loads(body)
        listed.update(j["id"] for j in page["jobs"])
        if not page["next_cursor"]:
            break
        cursor = page["next_cursor"]
    if c.conn:
        c.conn.close()
    lost = [i for i in accepted if i not in listed or i not in outcome]
    failed = [i for i in accepted if outcome.get(i) not in (None, "succeeded")]
    rss = peak_rss_mb(pid) if pid else None

    print("qmap load benchmark: %d jobs (%s%s), %d clients" % (
        args.jobs, os.path.basename(args.model), (" ?" + args.options) if args.options else "",
        args.clients))
    print("  accepted          %d (429/503 retries: %d, submit errors: %d)" % (
        len(accepted), retries[0], len(submit_errors)))
    print("  wall time         %.1f s" % elapsed)
    print("  throughput        %.2f jobs/s" % (len(accepted) / elapsed if elapsed else 0))
    print("  status latency    p50 %.1f ms, p99 %.1f ms (%d requests)" % (
        1000 * percentile(status_latency, 50), 1000 * percentile(status_latency, 99),
        len(status_latency)))
    print("  failed jobs       %d" % (len(failed) + len(submit_errors)))
    print("  lost jobs         %d" % len(lost))
    print("  server peak RSS   %s" % ("%.1f MB" % rss if rss is not None else "unknown (pass --pid)"))
    for e in submit_errors[:5]:
        print("  submit error: " + e)
    for i in failed[:5]:
        print("  failed: %s %s" % (i, outcome.get(i)))

    if proc:
        proc.terminate()
        proc.wait(30)
        tmp.cleanup()
    return 0 if not failed and not lost and not submit_errors else 1


if __name__ == "__main__":
    sys.exit(main())
