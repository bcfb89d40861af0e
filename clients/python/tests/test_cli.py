"""`python3 -m qmap_client` against the real qmap-server: remesh, batch,
status, jobs, cancel, exit codes."""

import json
import os
import pty
import re
import select
import shutil
import subprocess
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import qmap_client  # noqa: E402
from tests.qmap_test_server import (DATA_DIR, PACKAGE_DIR, Server, client_env, free_port,  # noqa: E402
                                    start_module, stop_module)

server = None
models = {}
tmp = None


def setUpModule():
    global server, models, tmp
    server, models, tmp = start_module("qmap-cli-test-")


def tearDownModule():
    stop_module(server, tmp)


def run(*args, env=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "qmap_client"] + [str(a) for a in args],
                          env=env or client_env(server.url), cwd=PACKAGE_DIR,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


class CliTest(unittest.TestCase):
    def assertExit(self, proc, code):
        self.assertEqual(proc.returncode, code,
                         "exit %d, wanted %d\nstdout:\n%s\nstderr:\n%s"
                         % (proc.returncode, code, proc.stdout, proc.stderr))

    def test_remesh_with_metrics_and_base(self):
        out = os.path.join(tmp, "knight-quads.obj")
        metrics = os.path.join(tmp, "knight.metrics.json")
        base = os.path.join(tmp, "knight-base.obj")
        p = run("remesh", models["knight.obj"], "-o", out, "--target-vertices", 300,
                "--metrics", metrics, "--base", base)
        self.assertExit(p, 0)
        with open(out) as f:
            faces = [l.split() for l in f if l.startswith("f ")]
        self.assertTrue(faces and all(len(f) == 5 for f in faces), "quads only")
        with open(metrics) as f:
            self.assertIn("hausdorff_over_diag", json.load(f))
        self.assertGreater(os.path.getsize(base), 0)
        # Not a terminal: plain lines, no carriage-return bar.
        self.assertIn("queued", p.stderr)
        self.assertNotIn("\r", p.stderr)
        self.assertIn("wrote " + out, p.stderr)

    def test_remesh_draco_output_and_quiet(self):
        out = os.path.join(tmp, "knight-quads.drc")
        p = run("remesh", models.get("knight.drc", models["knight.obj"]), "-o", out,
                "--target-vertices", 300, "-q")
        self.assertExit(p, 0)
        self.assertEqual(p.stderr, "")
        with open(out, "rb") as f:
            self.assertTrue(f.read().startswith(b"DRACO"))

    def test_progress_bar_on_a_terminal(self):
        out = os.path.join(tmp, "knight-tty.obj")
        master, slave = pty.openpty()
        proc = subprocess.Popen([sys.executable, "-m", "qmap_client", "remesh", models["knight.obj"],
                                 "-o", out, "--target-vertices", "300"],
                                env=client_env(server.url), cwd=PACKAGE_DIR, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        chunks = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    data = os.read(master, 4096)
                except OSError:
                    break
                if not data:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
        os.close(master)
        self.assertEqual(proc.wait(timeout=30), 0)
        screen = b"".join(chunks).decode(errors="replace")
        self.assertIn("\r", screen)
        self.assertIn("100%", screen)
        self.assertIn("[" + "#" * 30 + "]", screen)

    def test_batch_concurrent_rerunnable_with_failures(self):
        in_dir = os.path.join(tmp, "batch-in")
        out_dir = os.path.join(tmp, "batch-out")
        os.makedirs(in_dir)
        shutil.copy(models["knight.obj"], in_dir)
        shutil.copy(models["knight.obj"], os.path.join(in_dir, "second.obj"))
        if "knight.drc" in models:
            shutil.copy(models["knight.drc"], in_dir)
        with open(os.path.join(in_dir, "broken.obj"), "w") as f:
            f.write("this is not a mesh\n")
        with open(os.path.join(in_dir, "notes.txt"), "w") as f:
            f.write("ignored\n")
        p = run("batch", in_dir, out_dir, "--jobs", 3, "--target-vertices", 300)
        self.assertExit(p, 1)
        self.assertIn("broken.obj", p.stderr)
        self.assertIn("FAILED", p.stdout)
        self.assertIn("SJ median", p.stdout)
        # Each done row shows its inverted-quad count, as its metrics say.
        lines = p.stdout.splitlines()
        header = re.split(r"\s{2,}", next(l for l in lines if "SJ median" in l).strip())
        row = re.split(r"\s{2,}", next(l for l in lines if l.startswith("second")).strip())
        with open(os.path.join(out_dir, "second.metrics.json")) as f:
            inverted = json.load(f)["scaled_jacobian"]["inverted"]
        self.assertEqual(row[header.index("inverted")], str(inverted))
        expected = ["second"] + (["knight_obj", "knight_drc"] if "knight.drc" in models else ["knight"])
        for stem in expected:
            self.assertTrue(os.path.isfile(os.path.join(out_dir, stem + ".obj")), stem)
            self.assertTrue(os.path.isfile(os.path.join(out_dir, stem + ".metrics.json")), stem)
        self.assertIn("%d done, 0 skipped (already done), 1 failed" % len(expected), p.stdout)
        # Rerun without the broken file: everything is already done.
        os.unlink(os.path.join(in_dir, "broken.obj"))
        p = run("batch", in_dir, out_dir, "--jobs", 3, "--target-vertices", 300)
        self.assertExit(p, 0)
        self.assertIn("0 done, %d skipped (already done), 0 failed" % len(expected), p.stdout)

    def test_status_jobs_cancel(self):
        client = qmap_client.Client(server.url)
        job = client.submit(os.path.join(DATA_DIR, "stanford-bunny.obj"))
        p = run("status", job.id)
        self.assertExit(p, 0)
        self.assertIn(job.id, p.stdout)
        self.assertIn("status:", p.stdout)
        p = run("status", job.id, "--json")
        self.assertExit(p, 0)
        self.assertEqual(json.loads(p.stdout)["id"], job.id)
        p = run("jobs", "--limit", 5)
        self.assertExit(p, 0)
        self.assertIn(job.id, p.stdout)
        p = run("cancel", job.id)
        self.assertExit(p, 0)
        self.assertIn("cancelled", p.stdout)
        p = run("wait", job.id, "--wait-timeout", 20)
        self.assertExit(p, 1)
        self.assertIn("cancelled", p.stderr)
        p = run("jobs", "--status", "cancelled", "--json")
        self.assertExit(p, 0)
        self.assertIn(job.id, [json.loads(l)["id"] for l in p.stdout.splitlines()])
        p = run("cancel", job.id)
        self.assertExit(p, 0)
        self.assertIn("deleted", p.stdout)

    def test_exit_codes(self):
        p = run("remesh", models["knight.obj"], "-o", os.path.join(tmp, "x.obj"), "--level", 99)
        self.assertExit(p, 3)
        self.assertIn("bad_option", p.stderr)
        self.assertIn("level", p.stderr)
        p = run("status", "0" * 32)
        self.assertExit(p, 3)
        self.assertIn("not_found", p.stderr)
        p = run("remesh", os.path.join(tmp, "missing.obj"), "-o", os.path.join(tmp, "x.obj"))
        self.assertExit(p, 2)
        p = run("remesh")
        self.assertExit(p, 2)
        p = run("status", "abc", "--url", "http://127.0.0.1:%d" % free_port(), "--retries", 0)
        self.assertExit(p, 5)
        self.assertIn("cannot reach", p.stderr)
        p = run("health")
        self.assertExit(p, 0)

    def test_api_key_from_the_environment(self):
        keys = os.path.join(tmp, "keys")
        with open(keys, "w") as f:
            f.write("cli-secret-key-0123 cli\n")
        with Server(args=["--api-keys", keys], workers=1) as keyed:
            p = run("jobs", env=client_env(keyed.url))
            self.assertExit(p, 4)
            self.assertIn("QMAP_API_KEY", p.stderr)
            p = run("jobs", env=client_env(keyed.url, api_key="cli-secret-key-0123"))
            self.assertExit(p, 0)
            self.assertIn("no jobs", p.stdout)


if __name__ == "__main__":
    unittest.main()
