"""Retry, back-off and error mapping of the client, against a scripted fake
server on loopback (behaviours the real server cannot be made to show on
demand). The tests against the real qmap-server are in test_api.py."""

import email.utils
import http.server
import json
import os
import sys
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import qmap_client  # noqa: E402
from qmap_client import client as client_module  # noqa: E402
from tests.qmap_test_server import free_port  # noqa: E402

JOB = {"id": "0123456789abcdef0123456789abcdef", "status": "queued", "stage": "", "progress": 0}


class Script(http.server.BaseHTTPRequestHandler):
    """Answers each request with the next step for its method and path: a
    (status, headers, body) tuple, or "drop" to close without answering."""

    steps = {}
    seen = []
    lock = threading.Lock()

    def log_message(self, *args):
        pass

    def _handle(self):
        length = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(length) if length else b""
        path = self.path.split("?", 1)[0]
        with self.lock:
            Script.seen.append((self.command, self.path, body, dict(self.headers)))
            queue = Script.steps.get((self.command, path)) or []
            step = queue.pop(0) if len(queue) > 1 else (queue[0] if queue else (404, {}, b""))
        if step == "drop":
            self.close_connection = True
            self.connection.shutdown(2)
            return
        status, headers, payload = step
        if isinstance(payload, (dict, list)):
            payload = json.dumps(payload).encode()
        self.send_response(status)
        for k, v in headers.items():
            self.send_header(k, v)
        self.send_header("Content-Length", str(len(payload)))
        self.end_headers()
        self.wfile.write(payload)

    do_GET = do_POST = do_DELETE = _handle


class FakeServerTest(unittest.TestCase):
    def start(self, port=0, delay=0.0):
        def run():
            if delay:
                time.sleep(delay)
            self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", port), Script)
            self.ready.set()
            self.httpd.serve_forever(poll_interval=0.05)
        self.ready = threading.Event()
        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        if not delay:
            self.ready.wait(5)
            return self.httpd.server_address[1]
        return port

    def setUp(self):
        Script.steps = {}
        Script.seen = []
        self.httpd = None

    def tearDown(self):
        if self.httpd:
            self.httpd.shutdown()
            self.httpd.server_close()

    def client(self, port, **kw):
        kw.setdefault("backoff", 0.01)
        kw.setdefault("timeout", 5)
        return qmap_client.Client("http://127.0.0.1:%d" % port, **kw)

    def test_get_retried_after_503_with_retry_after(self):
        Script.steps[("GET", "/v1/jobs/abc")] = [
            (503, {"Retry-After": "0"}, {"error": {"code": "unavailable", "message": "busy"}}),
            "drop",
            (200, {}, dict(JOB, id="abc", status="running")),
        ]
        port = self.start()
        info = self.client(port).job("abc").status()
        self.assertEqual(info["status"], "running")
        self.assertEqual(len(Script.seen), 3)

    def test_post_retried_after_429_and_options_sent_as_query(self):
        Script.steps[("POST", "/v1/jobs")] = [
            (429, {"Retry-After": "0"}, {"error": {"code": "queue_full", "message": "full"}}),
            (202, {"Location": "/v1/jobs/" + JOB["id"]}, JOB),
        ]
        port = self.start()
        job = self.client(port, api_key="k1").submit(b"v 0 0 0\n", target_vertices=500, feature_angle=40.0)
        self.assertEqual(job.id, JOB["id"])
        self.assertEqual(len(Script.seen), 2)
        method, path, body, headers = Script.seen[-1]
        self.assertIn("target_vertices=500", path)
        self.assertIn("feature_angle=40.0", path)
        self.assertEqual(body, b"v 0 0 0\n")
        self.assertEqual(headers.get("Authorization"), "Bearer k1")

    def test_post_not_repeated_when_the_connection_breaks_after_sending(self):
        Script.steps[("POST", "/v1/jobs")] = ["drop", (202, {}, JOB)]
        port = self.start()
        with self.assertRaises(qmap_client.ConnectionFailedError) as ctx:
            self.client(port).submit(b"v 0 0 0\n")
        self.assertIn("not repeated", str(ctx.exception))
        self.assertEqual(len(Script.seen), 1)

    def test_post_retried_while_the_connection_is_refused(self):
        port = free_port()
        Script.steps[("POST", "/v1/jobs")] = [(202, {}, JOB)]
        self.start(port=port, delay=0.3)
        job = self.client(port, retries=8, backoff=0.1).submit(b"v 0 0 0\n")
        self.assertEqual(job.id, JOB["id"])
        self.assertEqual(len(Script.seen), 1)

    def test_unreachable_server_raises_after_the_retries(self):
        port = free_port()
        started = time.monotonic()
        with self.assertRaises(qmap_client.ConnectionFailedError) as ctx:
            self.client(port, retries=2).job("x").status()
        self.assertIn("3 attempts", str(ctx.exception))
        self.assertLess(time.monotonic() - started, 5)

    def test_error_body_becomes_an_exception_with_code_message_status(self):
        Script.steps[("POST", "/v1/jobs")] = [
            (400, {}, {"error": {"code": "bad_option", "message": "option 'level' must be in 0..16"}})]
        Script.steps[("GET", "/v1/jobs/nope")] = [
            (404, {}, {"error": {"code": "not_found", "message": "no such job"}})]
        Script.steps[("GET", "/v1/jobs/nope/result")] = [(409, {}, b"not JSON")]
        port = self.start()
        c = self.client(port)
        with self.assertRaises(qmap_client.BadRequestError) as ctx:
            c.submit(b"v 0 0 0\n", level=99)
        self.assertEqual((ctx.exception.status, ctx.exception.code), (400, "bad_option"))
        self.assertIn("level", ctx.exception.message)
        with self.assertRaises(qmap_client.NotFoundError) as ctx:
            c.job("nope").status()
        self.assertEqual(ctx.exception.code, "not_found")
        with self.assertRaises(qmap_client.ConflictError) as ctx:
            c.job("nope").result()
        self.assertEqual(ctx.exception.code, "http_409")

    def test_jobs_follow_the_cursor_and_stop_at_limit(self):
        pages = [(200, {}, {"jobs": [dict(JOB, id="j%d" % i) for i in range(k * 2, k * 2 + 2)],
                            "next_cursor": "c%d" % (k + 1) if k < 2 else None}) for k in range(3)]
        Script.steps[("GET", "/v1/jobs")] = pages + [pages[-1]]
        port = self.start()
        ids = [j.id for j in self.client(port).jobs(page_size=2)]
        self.assertEqual(ids, ["j0", "j1", "j2", "j3", "j4", "j5"])
        self.assertIn("cursor=c1", Script.seen[1][1])
        Script.steps[("GET", "/v1/jobs")] = [pages[0]]
        self.assertEqual([j.id for j in self.client(port).jobs(limit=1)], ["j0"])

    def test_job_ids_are_quoted_into_the_path(self):
        Script.steps[("GET", "/v1/jobs/..%2Fx")] = [(404, {}, {"error": {"code": "not_found", "message": "x"}})]
        port = self.start()
        with self.assertRaises(qmap_client.NotFoundError):
            self.client(port).job("../x").status()
        self.assertTrue(Script.seen[0][1].startswith("/v1/jobs/..%2Fx"))

    def test_tls_failures_are_not_retried(self):
        port = self.start()  # plain HTTP: the TLS handshake fails
        started = time.monotonic()
        with self.assertRaises(qmap_client.ConnectionFailedError) as ctx:
            qmap_client.Client("https://127.0.0.1:%d" % port, retries=5, backoff=1).job("x").status()
        self.assertIn("TLS", str(ctx.exception))
        self.assertIn("SSL_CERT_FILE", str(ctx.exception))
        self.assertLess(time.monotonic() - started, 1)


class HelpersTest(unittest.TestCase):
    def test_retry_after_seconds_and_dates(self):
        self.assertEqual(client_module._parse_retry_after("3"), 3.0)
        self.assertIsNone(client_module._parse_retry_after(None))
        self.assertIsNone(client_module._parse_retry_after("soon"))
        date = email.utils.formatdate(time.time() + 30, usegmt=True)
        self.assertAlmostEqual(client_module._parse_retry_after(date), 30, delta=2)

    def test_draco_detection_by_content_then_name(self):
        self.assertTrue(qmap_client.is_draco(b"DRACO\x02\x02"))
        self.assertFalse(qmap_client.is_draco(b"v 1 2 3\n", "x.drc"))
        self.assertTrue(qmap_client.is_draco(b"", "x.DRC"))

    def test_url_forms(self):
        c = qmap_client.Client("example.org:9000/qmap/")
        self.assertEqual(c.url, "http://example.org:9000/qmap")
        self.assertEqual(c._prefix, "/qmap")
        with self.assertRaises(ValueError):
            qmap_client.Client("ftp://example.org")


if __name__ == "__main__":
    unittest.main()
