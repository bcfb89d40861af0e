"""The curl scripts of clients/curl/ against the real qmap-server, run with
Debian's /bin/sh (dash) to keep them POSIX."""

import json
import os
import shutil
import subprocess
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from tests.qmap_test_server import (CURL_DIR, DATA_DIR, Server, client_env, # noqa: E402
                                    require_server, start_module, stop_module)

server = None
models = {}
tmp = None


def setUpModule():
    global server, models, tmp
    require_server()
    if not shutil.which("curl"):
        raise unittest.SkipTest("curl is not installed (docker/install-deps.sh installs it)")
    server, models, tmp = start_module("qmap-curl-test-")


def tearDownModule():
    stop_module(server, tmp)


def sh(script, *args, env=None):
    env = dict(env or client_env(server.url))
    env["QMAP_POLL_SECONDS"] = "0.2"
    return subprocess.run(["/bin/sh", os.path.join(CURL_DIR, script)] + [str(a) for a in args],
                          env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)


class CurlTest(unittest.TestCase):
    def ok(self, proc):
        self.assertEqual(proc.returncode, 0, "stdout:\n%s\nstderr:\n%s" % (proc.stdout, proc.stderr))
        return proc.stdout.strip()

    def test_remesh_round_trip_obj(self):
        out = os.path.join(tmp, "knight-curl.obj")
        self.ok(sh("qmap-remesh.sh", models["knight.obj"], out, "target_vertices=300"))
        with open(out) as f:
            faces = [l.split() for l in f if l.startswith("f ")]
        self.assertTrue(faces and all(len(f) == 5 for f in faces))
        with open(os.path.join(tmp, "knight-curl.metrics.json")) as f:
            self.assertTrue(json.load(f)["quad_only"])

    def test_submit_draco_wait_download_all(self):
        mesh = models.get("knight.drc") or models["knight.obj"]
        job_id = self.ok(sh("qmap-submit.sh", mesh, "target_vertices=300", "feature_angle=60"))
        self.assertRegex(job_id, "^[0-9a-f]{32}$")
        record = json.loads(self.ok(sh("qmap-wait.sh", job_id)))
        self.assertEqual(record["status"], "succeeded")
        for what, name in (("result", "r.drc"), ("base", "b.obj"), ("metrics", "m.json")):
            fmt = ["drc"] if what == "result" else []
            self.ok(sh("qmap-download.sh", job_id, what, os.path.join(tmp, name), *fmt))
        with open(os.path.join(tmp, "r.drc"), "rb") as f:
            self.assertTrue(f.read().startswith(b"DRACO"))
        with open(os.path.join(tmp, "m.json")) as f:
            self.assertIn("scaled_jacobian", json.load(f))

    def test_cancel_and_errors(self):
        job_id = self.ok(sh("qmap-submit.sh", os.path.join(DATA_DIR, "stanford-bunny.obj")))
        p = sh("qmap-download.sh", job_id, "result", os.path.join(tmp, "early.obj"))
        self.assertNotEqual(p.returncode, 0)
        self.assertIn("not_ready", p.stderr)
        self.assertFalse(os.path.exists(os.path.join(tmp, "early.obj")))
        self.assertEqual(json.loads(self.ok(sh("qmap-cancel.sh", job_id)))["status"], "cancelled")
        p = sh("qmap-wait.sh", job_id)
        self.assertEqual(p.returncode, 1)
        self.assertEqual(json.loads(p.stdout)["status"], "cancelled")
        p = sh("qmap-submit.sh", models["knight.obj"], "level=99")
        self.assertNotEqual(p.returncode, 0)
        self.assertIn("bad_option", p.stderr)

    def test_api_key(self):
        keys = os.path.join(tmp, "keys")
        with open(keys, "w") as f:
            f.write("curl-secret-key-0123 curl\n")
        with Server(args=["--api-keys", keys], workers=1) as keyed:
            p = sh("qmap-submit.sh", models["knight.obj"], env=client_env(keyed.url))
            self.assertNotEqual(p.returncode, 0)
            self.assertIn("unauthorized", p.stderr)
            env = client_env(keyed.url, api_key="curl-secret-key-0123")
            job_id = self.ok(sh("qmap-submit.sh", models["knight.obj"], "target_vertices=300", env=env))
            self.ok(sh("qmap-wait.sh", job_id, env=env))


if __name__ == "__main__":
    unittest.main()
