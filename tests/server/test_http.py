"""End-to-end tests of qmap-server: the real binary on an ephemeral port
(--port 0; the port is read from its log line), driven over HTTP with the
standard library, responses checked against proto/openapi.yaml's schemas.

Run by ctest with QMAP_SERVER, QMAP_CLI, QMAP_TEST_DATA_DIR and QMAP_PROTO_DIR in
the environment, with Debian's python3 (python3-jsonschema, python3-yaml).
`test_http.py fast` runs the default suite (small models); `test_http.py slow`
submits every model of tests/data as raw OBJ, as multipart and as Draco."""
import http.client
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import jsonschema
import yaml

SERVER = os.environ["QMAP_SERVER"]
QMAP = os.environ["QMAP_CLI"]
DATA = os.environ["QMAP_TEST_DATA_DIR"]
PROTO = os.environ["QMAP_PROTO_DIR"]

KNIGHT = os.path.join(DATA, "decimated-knight.off")
SPOT = os.path.join(DATA, "spot.obj")
SUZANNE = os.path.join(DATA, "suzanne.obj")
FAST = "target_vertices=1500"  # small remeshes keep the suite fast

with open(os.path.join(PROTO, "openapi.yaml")) as f:
    OPENAPI = yaml.safe_load(f)
with open(os.path.join(PROTO, "metrics.schema.json")) as f:
    METRICS_SCHEMA = json.load(f)


def check_schema(instance, name):
    # openapi.yaml's "metrics.schema.json" resolves next to it, to the
    # metrics schema's own $id.
    base = METRICS_SCHEMA["$id"].rsplit("/", 1)[0] + "/openapi.yaml"
    resolver = jsonschema.RefResolver(base_uri=base, referrer=OPENAPI,
                                      store={METRICS_SCHEMA["$id"]: METRICS_SCHEMA})
    jsonschema.Draft202012Validator(
        {"$ref": "#/components/schemas/" + name}, resolver=resolver).validate(instance)


def read(path):
    with open(path, "rb") as f:
        return f.read()


class Server:
    """One qmap-server process on a free port with its own data directory."""

    def __init__(self, data_dir, *args):
        self.data_dir = data_dir
        self.args = list(args)
        self.log = []
        self.proc = subprocess.Popen(
            [SERVER, "--port", "0", "--data-dir", data_dir, *self.args],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.port = None
        ready = threading.Event()

        def drain():
            for line in self.proc.stderr:
                self.log.append(line)
                m = re.search(r"listening on http://([^:]+):(\d+)", line)
                if m:
                    self.port = int(m.group(2))
                    ready.set()
            ready.set()

        self.reader = threading.Thread(target=drain, daemon=True)
        self.reader.start()
        if not ready.wait(30) or self.port is None:
            self.proc.kill()
            raise RuntimeError("qmap-server did not start:\n" + "".join(self.log))

    def request(self, method, path, body=None, headers=None, timeout=60):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        try:
            conn.request(method, path, body=body, headers=headers or {})
            r = conn.getresponse()
            return r.status, {k.lower(): v for k, v in r.getheaders()}, r.read()
        finally:
            conn.close()

    def json(self, method, path, body=None, headers=None):
        status, h, data = self.request(method, path, body, headers)
        return status, h, (json.loads(data) if data else None)

    def submit(self, path, query="", headers=None):
        status, h, job = self.json("POST", "/v1/jobs" + ("?" + query if query else ""),
                                   read(path), headers)
        assert status == 202, (status, job)
        return job

    def wait(self, job_id, statuses=("succeeded", "failed", "cancelled"), timeout=120,
             headers=None):
        end = time.time() + timeout
        while time.time() < end:
            status, _, job = self.json("GET", "/v1/jobs/" + job_id, headers=headers)
            assert status == 200, (status, job)
            if job["status"] in statuses:
                return job
            time.sleep(0.02)
        raise AssertionError("job %s not %s after %d s: %s" % (job_id, statuses, timeout, job))

    def busy_workers(self):
        _, _, text = self.request("GET", "/metrics")
        return int(re.search(rb"^qmap_workers_busy (\d+)$", text, re.M).group(1))

    def stop(self, sig=signal.SIGTERM, timeout=30):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self.reader.join(5)
        return rc


def read_until_closed(sock):
    """Everything the server sends until it closes the connection (a reply
    may come in several segments), then closes our end."""
    raw = b""
    while True:
        chunk = sock.recv(65536)
        if not chunk:
            break
        raw += chunk
    sock.close()
    return raw.decode()


def multipart(fields):
    """fields: list of (name, filename or None, bytes). Returns (body, content type)."""
    boundary = "qmap-test-boundary-7d1f"
    out = b""
    for name, filename, data in fields:
        disp = 'form-data; name="%s"' % name
        if filename:
            disp += '; filename="%s"' % filename
        out += b"--" + boundary.encode() + b"\r\nContent-Disposition: " + disp.encode()
        out += b"\r\nContent-Type: application/octet-stream\r\n\r\n" + data + b"\r\n"
    out += b"--" + boundary.encode() + b"--\r\n"
    return out, "multipart/form-data; boundary=" + boundary


def obj_faces(text, uvs=True):
    """Face counts by size and the number of vt lines; with uvs, every corner
    must name a texture coordinate (f v/vt ...)."""
    sizes = {}
    vt = 0
    for line in text.splitlines():
        if line.startswith("f "):
            corners = line.split()[1:]
            sizes[len(corners)] = sizes.get(len(corners), 0) + 1
            if uvs:
                assert all(len(c.split("/")) > 1 and c.split("/")[1] for c in corners), line
        elif line.startswith("vt "):
            vt += 1
    return sizes, vt


class ServerTestCase(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.addCleanup(self.tmp.cleanup)
        self.servers = []

    def tearDown(self):
        for s in self.servers:
            s.stop(signal.SIGKILL)

    def start(self, *args, data_dir=None):
        s = Server(data_dir or os.path.join(self.tmp.name, "data"), *args)
        self.servers.append(s)
        return s

    def assert_error(self, response, status, code=None, contains=None):
        got, headers, body = response
        self.assertEqual(got, status, body)
        error = json.loads(body) if isinstance(body, (bytes, str)) else body
        check_schema(error, "Error")
        if code:
            self.assertEqual(error["error"]["code"], code, error)
        if contains:
            self.assertIn(contains, error["error"]["message"])
        return headers

    def check_finished_job(self, s, job, headers=None):
        self.assertEqual(job["status"], "succeeded", job)
        check_schema(job, "Job")
        jid = job["id"]
        status, h, obj = s.request("GET", "/v1/jobs/%s/result?format=obj" % jid, headers=headers)
        self.assertEqual(status, 200)
        sizes, vt = obj_faces(obj.decode())
        self.assertEqual(set(sizes), {4}, sizes)  # quads only
        self.assertGreater(vt, 0)
        status, _, drc = s.request("GET", "/v1/jobs/%s/result?format=drc" % jid, headers=headers)
        self.assertEqual(status, 200)
        self.assertTrue(drc.startswith(b"DRACO"))
        status, _, base = s.request("GET", "/v1/jobs/%s/base" % jid, headers=headers)
        self.assertEqual(status, 200)
        base_sizes, _ = obj_faces(base.decode(), uvs=False)
        self.assertEqual(set(base_sizes), {4}, base_sizes)
        status, _, metrics = s.json("GET", "/v1/jobs/%s/metrics" % jid, headers=headers)
        self.assertEqual(status, 200)
        check_schema(metrics, "Metrics")
        self.assertTrue(metrics["quad_only"])
        self.assertEqual(metrics["faces"], sizes[4])
        return obj, drc, base, metrics


class FastTest(ServerTestCase):
    def test_submit_raw_multipart_and_draco_then_fetch_list_events_delete(self):
        s = self.start("--workers", "2")
        status, _, health = s.json("GET", "/healthz")
        self.assertEqual((status, health["status"]), (200, "ok"))
        status, _, ready = s.json("GET", "/readyz")
        self.assertEqual(status, 200)
        check_schema(ready, "Readiness")

        # Raw OBJ body with options as query parameters.
        status, headers, job = s.json("POST", "/v1/jobs?" + FAST + "&feature_angle=0",
                                      read(SUZANNE), {"Content-Type": "model/obj"})
        self.assertEqual(status, 202, job)
        check_schema(job, "Job")
        self.assertEqual(headers["location"], "/v1/jobs/" + job["id"])
        self.assertEqual(job["status"], "queued")
        self.assertEqual(job["options"]["target_vertices"], 1500)
        self.assertEqual(job["input"], {"format": "obj", "vertices": 507, "faces": 500})
        raw = job

        # Multipart: mesh part + options JSON part (curl -F).
        body, ctype = multipart([("mesh", "knight.off", read(KNIGHT)),
                                 ("options", None, b'{"target_vertices": 1200}')])
        status, _, job = s.json("POST", "/v1/jobs", body, {"Content-Type": ctype})
        self.assertEqual(status, 202, job)
        self.assertEqual(job["options"]["target_vertices"], 1200)
        self.assertEqual(job["input"]["format"], "off")
        multi = job

        # Draco bytes (written by the CLI), detected by content.
        drc_path = os.path.join(self.tmp.name, "knight.drc")
        r = subprocess.run([QMAP, "convert", KNIGHT, "-o", drc_path], capture_output=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        draco = s.submit(drc_path, FAST)
        self.assertEqual(draco["input"]["format"], "drc")

        # Server-sent events of the Draco job, until it ends.
        conn = http.client.HTTPConnection("127.0.0.1", s.port, timeout=120)
        conn.request("GET", "/v1/jobs/%s/events" % draco["id"])
        resp = conn.getresponse()
        self.assertEqual(resp.status, 200)
        self.assertTrue(resp.getheader("Content-Type").startswith("text/event-stream"))
        events = []
        event = None
        for line in resp:
            line = line.decode().rstrip("\r\n")
            if line.startswith("event: "):
                event = line[7:]
            elif line.startswith("data: "):
                events.append((event, json.loads(line[6:])))
                if event == "end":
                    break
        conn.close()
        self.assertEqual(events[-1][0], "end")
        for _, j in events:
            check_schema(j, "Job")
        progress = [j["progress"] for _, j in events]
        self.assertEqual(progress, sorted(progress))

        results = {}
        for j in (raw, multi, draco):
            done = s.wait(j["id"])
            results[j["id"]] = self.check_finished_job(s, done)
            self.assertIsNotNone(done["finished_at"])
            self.assertEqual(done["progress"], 1)

        # Listing: newest first, paginated with the cursor.
        status, _, page = s.json("GET", "/v1/jobs?limit=2")
        self.assertEqual(status, 200)
        check_schema(page, "JobList")
        self.assertEqual([j["id"] for j in page["jobs"]], [draco["id"], multi["id"]])
        self.assertEqual(page["next_cursor"], multi["id"])
        status, _, page2 = s.json("GET", "/v1/jobs?limit=2&cursor=" + page["next_cursor"])
        self.assertEqual([j["id"] for j in page2["jobs"]], [raw["id"]])
        self.assertIsNone(page2["next_cursor"])
        status, _, filtered = s.json("GET", "/v1/jobs?status=failed")
        self.assertEqual(filtered["jobs"], [])

        # Prometheus metrics.
        status, headers, text = s.request("GET", "/metrics")
        self.assertEqual(status, 200)
        text = text.decode()
        self.assertIn('qmap_jobs{status="succeeded"} 3', text)
        for name in ("qmap_queue_depth", "qmap_workers_busy", "qmap_job_duration_seconds_bucket",
                     "qmap_job_duration_seconds_count 3", 'qmap_http_requests_total{code="202"} 3'):
            self.assertIn(name, text)

        # Deleting a finished job removes it and its files.
        job_dir = os.path.join(s.data_dir, "jobs", raw["id"])
        self.assertTrue(os.path.isdir(job_dir))
        status, _, _ = s.request("DELETE", "/v1/jobs/" + raw["id"])
        self.assertEqual(status, 204)
        self.assertFalse(os.path.exists(job_dir))
        self.assert_error(s.request("GET", "/v1/jobs/" + raw["id"]), 404, "not_found")
        self.assertEqual(s.stop(), 0)

    def test_every_error_status(self):
        s = self.start("--workers", "1", "--max-queued", "2", "--max-upload-mb", "3")
        # 400: bad options, naming the option; bad parameters.
        self.assert_error(s.request("POST", "/v1/jobs?bogus=1", read(KNIGHT)), 400,
                          "unknown_option", "'bogus'")
        self.assert_error(s.request("POST", "/v1/jobs?level=99", read(KNIGHT)), 400,
                          "bad_option", "'level'")
        self.assert_error(s.request("POST", "/v1/jobs?target_vertices=many", read(KNIGHT)), 400,
                          "bad_option", "'target_vertices'")
        self.assert_error(s.request("POST", "/v1/jobs?extraordinary_goal=-2", read(KNIGHT)), 400,
                          "bad_option", "'extraordinary_goal'")
        body, ctype = multipart([("mesh", "k.off", read(KNIGHT)), ("options", None, b"{nope")])
        self.assert_error(s.request("POST", "/v1/jobs", body, {"Content-Type": ctype}), 400,
                          "bad_options")
        body, ctype = multipart([("mesh", "k.off", read(KNIGHT)),
                                 ("options", None, b'{"keyframe_distance": "far"}')])
        self.assert_error(s.request("POST", "/v1/jobs", body, {"Content-Type": ctype}), 400,
                          "bad_option", "'keyframe_distance'")
        body, ctype = multipart([("options", None, b"{}")])
        self.assert_error(s.request("POST", "/v1/jobs", body, {"Content-Type": ctype}), 400,
                          "missing_mesh")
        self.assert_error(s.request("POST", "/v1/jobs", b""), 400, "missing_mesh")
        self.assert_error(s.request("GET", "/v1/jobs?status=done"), 400, "bad_status")
        self.assert_error(s.request("GET", "/v1/jobs?limit=0"), 400, "bad_limit")
        self.assert_error(s.request("GET", "/v1/jobs?cursor=../../etc"), 400, "bad_cursor")
        # 404: unknown job, malformed ids (never reach the filesystem), unknown routes.
        self.assert_error(s.request("GET", "/v1/jobs/" + "0" * 32), 404, "not_found")
        self.assert_error(s.request("GET", "/v1/jobs/..%2F..%2Fjobs.sqlite3"), 404, "not_found")
        self.assert_error(s.request("GET", "/v1/jobs/ABCDEF/result"), 404, "not_found")
        self.assert_error(s.request("DELETE", "/v1/jobs/" + "f" * 32), 404, "not_found")
        self.assert_error(s.request("GET", "/v2/anything"), 404)
        # 415: not a mesh format.
        self.assert_error(s.request("POST", "/v1/jobs", b"\x00\x01hello, not a mesh\xff"), 415,
                          "unsupported_format")
        # 422: the foundation's validation messages.
        self.assert_error(s.request("POST", "/v1/jobs", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n"),
                          422, "index_out_of_range", "line 4")
        moebius = []
        for i in range(8):
            t = 2 * math.pi * i / 8
            w = (0.3 * math.cos(t / 2) * math.cos(t), 0.3 * math.cos(t / 2) * math.sin(t),
                 0.3 * math.sin(t / 2))
            for side in (-1, 1):
                moebius.append("v %.6f %.6f %.6f" % (math.cos(t) + side * w[0],
                                                     math.sin(t) + side * w[1], side * w[2]))
        moebius += ["f %d %d %d %d" % (2 * i + 1, 2 * i + 3, 2 * i + 4, 2 * i + 2)
                    for i in range(7)] + ["f 15 2 1 16"]
        self.assert_error(s.request("POST", "/v1/jobs", "\n".join(moebius).encode()), 422,
                          "non_orientable")
        # 413 before the body is read: a 4 MB Content-Length, only a few bytes sent.
        sock = socket.create_connection(("127.0.0.1", s.port), timeout=10)
        sock.sendall(b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: 4000000\r\n\r\nv 0 0 0\n")
        # The server then closes the connection (the rest of the body is not
        # read as further requests).
        sock.settimeout(5)
        reply = read_until_closed(sock)
        self.assertTrue(reply.startswith("HTTP/1.1 413"), reply)
        self.assertIn("payload_too_large", reply)
        # With "Expect: 100-continue" the refusal comes instead of the 100, so
        # the client never sends the body.
        sock = socket.create_connection(("127.0.0.1", s.port), timeout=10)
        sock.sendall(b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: 4000000\r\n"
                     b"Expect: 100-continue\r\n\r\n")
        reply = read_until_closed(sock)
        head, _, body = reply.partition("\r\n\r\n")
        self.assertTrue(head.startswith("HTTP/1.1 413"), reply)
        self.assertEqual(json.loads(body)["error"]["code"], "payload_too_large")
        # ... and a chunked upload (no Content-Length) stops being read past the limit.
        conn = http.client.HTTPConnection("127.0.0.1", s.port, timeout=30)

        def chunks():
            for _ in range(64):
                yield b"# padding " + b"x" * 65536 + b"\n"
        try:
            conn.request("POST", "/v1/jobs", body=chunks(), encode_chunked=True)
            resp = conn.getresponse()
            self.assertEqual(resp.status, 413)
            self.assertEqual(json.loads(resp.read())["error"]["code"], "payload_too_large")
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server closed the connection while we were still sending: refused too
        finally:
            conn.close()

        # 409 while not finished, 429 + Retry-After when the queue is full, and
        # cancelling a running job (it stops within a second).
        running = s.submit(SPOT)
        s.wait(running["id"], ("running",))
        queued = [s.submit(KNIGHT, FAST), s.submit(KNIGHT, FAST)]
        for what in ("result", "base", "metrics"):
            self.assert_error(s.request("GET", "/v1/jobs/%s/%s" % (queued[0]["id"], what)), 409,
                              "not_ready")
        headers = self.assert_error(s.request("POST", "/v1/jobs", read(KNIGHT)), 429, "queue_full")
        self.assertGreater(int(headers["retry-after"]), 0)
        status, _, ready = s.json("GET", "/readyz")
        self.assertEqual((status, ready["status"]), (503, "queue_full"))
        check_schema(ready, "Readiness")
        self.assertEqual(s.busy_workers(), 1)
        t0 = time.time()
        status, _, job = s.json("DELETE", "/v1/jobs/" + running["id"])
        self.assertEqual((status, job["status"]), (200, "cancelled"))
        check_schema(job, "Job")
        # The queued jobs are cancelled at once too.
        for q in queued:
            status, _, job = s.json("DELETE", "/v1/jobs/" + q["id"])
            self.assertEqual((status, job["status"]), (200, "cancelled"))
        while s.busy_workers() != 0:
            self.assertLess(time.time() - t0, 1.0, "the cancelled job is still running")
            time.sleep(0.02)
        self.assert_error(s.request("GET", "/v1/jobs/%s/result" % running["id"]), 409,
                          "not_ready", "cancelled")
        self.assertEqual(s.wait(running["id"])["status"], "cancelled")
        status, _, _ = s.json("GET", "/readyz")
        self.assertEqual(status, 200)
        self.assertEqual(s.stop(), 0)

        # 422 for a mesh over --max-faces.
        s = self.start("--max-faces", "1000", data_dir=os.path.join(self.tmp.name, "d2"))
        self.assert_error(s.request("POST", "/v1/jobs", read(SPOT)), 422, "too_many_faces",
                          "--max-faces")
        self.assertEqual(s.stop(), 0)

    def test_auth_keys_and_per_key_visibility(self):
        keys = os.path.join(self.tmp.name, "keys.txt")
        with open(keys, "w") as f:
            f.write("# qmap keys\nalice-secret-key-0001 alice\n\nbob-secret-key-00002\n")
        s = self.start("--api-keys", keys, "--workers", "1")
        self.assertTrue(any("auth is on" in l for l in s.log), s.log)
        alice = {"Authorization": "Bearer alice-secret-key-0001"}
        bob = {"Authorization": "Bearer bob-secret-key-00002"}
        for headers in ({}, {"Authorization": "Bearer wrong-key-000000000"},
                        {"Authorization": "alice-secret-key-0001"}):
            h = self.assert_error(s.request("POST", "/v1/jobs", read(KNIGHT), headers), 401,
                                  "unauthorized")
            self.assertEqual(h.get("www-authenticate"), "Bearer")
            self.assert_error(s.request("GET", "/v1/jobs", headers=headers), 401, "unauthorized")
        # Health and metrics stay open (for probes and Prometheus).
        self.assertEqual(s.request("GET", "/healthz")[0], 200)
        self.assertEqual(s.request("GET", "/metrics")[0], 200)
        job = s.submit(KNIGHT, FAST, alice)
        for path in ("", "/result", "/metrics", "/events"):
            self.assert_error(s.request("GET", "/v1/jobs/" + job["id"] + path, headers=bob), 404,
                              "not_found")
        self.assert_error(s.request("DELETE", "/v1/jobs/" + job["id"], headers=bob), 404)
        self.assertEqual(s.json("GET", "/v1/jobs", headers=bob)[2]["jobs"], [])
        self.assertEqual([j["id"] for j in s.json("GET", "/v1/jobs", headers=alice)[2]["jobs"]],
                         [job["id"]])
        done = s.wait(job["id"], headers=alice)
        self.check_finished_job(s, done, alice)
        self.assertEqual(s.stop(), 0)

        # Auth off: no header needed, and the log says so.
        s = self.start(data_dir=os.path.join(self.tmp.name, "open"))
        self.assertTrue(any("auth is off" in l for l in s.log), s.log)
        self.assertEqual(s.request("GET", "/v1/jobs")[0], 200)
        self.assertEqual(s.stop(), 0)

    def test_command_line(self):
        r = subprocess.run([SERVER, "--help"], capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 0)
        for flag in ("--host", "--port", "--workers", "--data-dir", "--max-upload-mb",
                     "--max-queued", "--job-timeout-s", "--retention-hours", "--api-keys",
                     "--max-faces"):
            self.assertIn(flag, r.stdout)
        empty_keys = os.path.join(self.tmp.name, "empty-keys")
        open(empty_keys, "w").close()
        for args in (["--bogus"], ["--port", "http"], ["--workers", "0"], ["--port"],
                     ["--api-keys", os.path.join(self.tmp.name, "missing")],
                     ["--api-keys", empty_keys]):
            r = subprocess.run([SERVER, *args], capture_output=True, text=True, timeout=30)
            self.assertEqual(r.returncode, 2, (args, r.stderr))
            self.assertIn("qmap-server: error:", r.stderr)
        # A port in use is an error at startup (exit 1), not a hang.
        s = self.start()
        r = subprocess.run([SERVER, "--port", str(s.port), "--data-dir",
                            os.path.join(self.tmp.name, "other")],
                           capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertIn("cannot bind", r.stderr)
        # So is a data directory another server has open.
        r = subprocess.run([SERVER, "--port", "0", "--data-dir", s.data_dir],
                           capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertIn("in use by another process", r.stderr)

    def test_slow_clients_time_out_and_excess_connections_get_503(self):
        s = self.start("--http-threads", "2", "--max-pending-connections", "1",
                       "--read-timeout-s", "2")
        # Two silent connections hold both handler threads, a third waits.
        idle = [socket.create_connection(("127.0.0.1", s.port), timeout=10) for _ in range(3)]
        for sock in idle:
            sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")  # never finishes its headers
        time.sleep(0.3)
        # One more is answered at once by the overflow thread, without waiting.
        t0 = time.time()
        status, headers, body = s.request("GET", "/healthz", timeout=5)
        self.assertLess(time.time() - t0, 1.5)
        self.assertEqual(status, 503, body)
        self.assertEqual(json.loads(body)["error"]["code"], "overloaded")
        self.assertIn("retry-after", headers)
        # The slow clients are dropped after the read timeout ...
        for sock in idle[:2]:
            sock.settimeout(10)
            t0 = time.time()
            reply = b""
            while True:  # at most a 400 for the incomplete request, then closed
                chunk = sock.recv(4096)
                if not chunk:
                    break
                reply += chunk
            self.assertTrue(reply == b"" or reply.startswith(b"HTTP/1.1 400"), reply)
            self.assertLess(time.time() - t0, 6)
        for sock in idle:
            sock.close()
        # ... and the server serves again.
        end = time.time() + 10
        while s.request("GET", "/healthz")[0] != 200:
            self.assertLess(time.time(), end)
            time.sleep(0.1)
        self.assertEqual(s.stop(), 0)

    def test_job_timeout_fails_the_job(self):
        s = self.start("--workers", "1", "--job-timeout-s", "1")
        job = s.submit(SPOT)
        done = s.wait(job["id"], timeout=30)
        self.assertEqual(done["status"], "failed", done)
        self.assertEqual(done["error"]["code"], "timeout")
        check_schema(done, "Job")
        self.assertEqual(s.stop(), 0)

    def test_retention_expires_finished_jobs_with_their_files(self):
        s = self.start("--workers", "1", "--retention-hours", "0.0005")  # 1.8 s
        job = s.wait(s.submit(KNIGHT, FAST)["id"])
        self.assertEqual(job["status"], "succeeded")
        end = time.time() + 20
        while s.request("GET", "/v1/jobs/" + job["id"])[0] != 404:
            self.assertLess(time.time(), end, "the finished job did not expire")
            time.sleep(0.2)
        # The row goes first (a visible job always has its files), then the
        # directory, on the retention thread: give that second step a moment.
        job_dir = os.path.join(s.data_dir, "jobs", job["id"])
        end = time.time() + 5
        while os.path.exists(job_dir):
            self.assertLess(time.time(), end, "the expired job's files stayed on disk")
            time.sleep(0.05)
        self.assertEqual(s.stop(), 0)

    def test_kill_9_while_running_then_restart_finishes_and_results_are_identical(self):
        data = os.path.join(self.tmp.name, "durable")
        s = self.start("--workers", "1", data_dir=data)
        first = s.wait(s.submit(KNIGHT, FAST)["id"])
        before = self.check_finished_job(s, first)
        running = s.submit(SPOT)
        queued = s.submit(SUZANNE, FAST)
        s.wait(running["id"], ("running",))
        time.sleep(0.3)
        s.proc.kill()  # SIGKILL: no chance to clean up
        s.proc.wait()
        s = self.start("--workers", "1", data_dir=data)
        self.assertTrue(any("queued from a previous run" in l for l in s.log), s.log)
        # Every accepted job is there; the interrupted one runs again.
        again = s.wait(running["id"], timeout=180)
        self.assertEqual(again["status"], "succeeded", again)
        self.assertEqual(again["attempts"], 2)
        self.check_finished_job(s, again)
        self.check_finished_job(s, s.wait(queued["id"]))
        after = self.check_finished_job(s, s.json("GET", "/v1/jobs/" + first["id"])[2])
        self.assertEqual(before, after)  # result OBJ, Draco, base, metrics byte-identical
        self.assertEqual(s.stop(), 0)

    def test_sigterm_requeues_the_running_job_and_exits_0(self):
        data = os.path.join(self.tmp.name, "graceful")
        s = self.start("--workers", "1", data_dir=data)
        job = s.submit(SPOT)
        s.wait(job["id"], ("running",))
        # A client following the job's events hears of the shutdown.
        conn = http.client.HTTPConnection("127.0.0.1", s.port, timeout=30)
        conn.request("GET", "/v1/jobs/%s/events" % job["id"])
        events = conn.getresponse()
        self.assertEqual(events.readline().decode().strip(), "event: progress")
        t0 = time.time()
        self.assertEqual(s.stop(signal.SIGTERM), 0)
        self.assertLess(time.time() - t0, 5)
        self.assertTrue(any("stopped" in l for l in s.log), s.log)
        self.assertIn(b"event: shutdown", events.read())
        conn.close()
        s = self.start("--workers", "1", data_dir=data)
        status, _, requeued = s.json("GET", "/v1/jobs/" + job["id"])
        self.assertIn(requeued["status"], ("queued", "running"))
        done = s.wait(job["id"], timeout=180)
        self.assertEqual(done["status"], "succeeded")
        self.assertEqual(done["attempts"], 2)
        self.assertEqual(s.stop(signal.SIGINT), 0)


class SlowTest(ServerTestCase):
    def test_every_model_as_obj_multipart_and_draco(self):
        s = self.start("--workers", "2")
        models = sorted(f for f in os.listdir(DATA) if f.endswith((".obj", ".off")))
        jobs = []
        for model in models:
            name = os.path.splitext(model)[0]
            obj = os.path.join(self.tmp.name, name + ".obj")
            drc = os.path.join(self.tmp.name, name + ".drc")
            for out in (obj, drc):
                r = subprocess.run([QMAP, "convert", os.path.join(DATA, model), "-o", out],
                                   capture_output=True)
                self.assertEqual(r.returncode, 0, r.stderr)
            jobs.append((model, "obj", s.submit(obj)))
            body, ctype = multipart([("mesh", name + ".obj", read(obj)),
                                     ("options", None, b'{"target_vertices": 5000}')])
            status, _, job = s.json("POST", "/v1/jobs", body, {"Content-Type": ctype})
            self.assertEqual(status, 202, job)
            jobs.append((model, "multipart", job))
            # The Draco file is what the CLI wrote; every one must read back.
            info = subprocess.run([QMAP, "info", drc], capture_output=True, text=True)
            self.assertEqual(info.returncode, 0, info.stderr)
            jobs.append((model, "drc", s.submit(drc)))
        failures = []
        for model, how, job in jobs:
            done = s.wait(job["id"], timeout=900)
            if done["status"] != "succeeded":
                failures.append((model, how, done["error"]))
                continue
            with self.subTest(model=model, how=how):
                self.check_finished_job(s, done)
        self.assertEqual(failures, [])
        self.assertEqual(s.stop(), 0)


if __name__ == "__main__":
    suite = sys.argv[1] if len(sys.argv) > 1 else "fast"
    cls = SlowTest if suite == "slow" else FastTest
    tests = unittest.defaultTestLoader.loadTestsFromTestCase(cls)
    result = unittest.TextTestRunner(verbosity=2).run(tests)
    sys.exit(0 if result.wasSuccessful() else 1)
