"""The Python API against the real qmap-server (started here on an ephemeral
port with a temporary data dir)."""

import os
import shutil
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import qmap_client  # noqa: E402
from tests.qmap_test_server import (DATA_DIR, Server, # noqa: E402
                                    start_module, stop_module)

FAST = {"target_vertices": 300}
server = None
models = {}
tmp = None


def setUpModule():
    global server, models, tmp
    server, models, tmp = start_module("qmap-api-test-")


def tearDownModule():
    stop_module(server, tmp)


def obj_stats(data):
    text = data.decode()
    faces = [l.split()[1:] for l in text.splitlines() if l.startswith("f ")]
    return {"v": sum(1 for l in text.splitlines() if l.startswith("v ")),
            "vt": sum(1 for l in text.splitlines() if l.startswith("vt ")),
            "faces": faces}


class ApiTest(unittest.TestCase):
    def setUp(self):
        self.client = qmap_client.Client(server.url, timeout=30)

    def test_health(self):
        self.assertTrue(self.client.health())
        self.assertTrue(self.client.ready())

    def test_submit_obj_wait_and_fetch_everything(self):
        job = self.client.submit(models["knight.obj"], **FAST)
        self.assertEqual(len(job.id), 32)
        self.assertIn(job.info["status"], ("queued", "running"))
        seen = []
        info = job.wait(progress=seen.append, timeout=60)
        self.assertEqual(info["status"], "succeeded")
        self.assertTrue(seen and seen[-1]["status"] == "succeeded")
        progress = [s["progress"] for s in seen]
        self.assertEqual(progress, sorted(progress))
        self.assertEqual(info["input"]["format"], "obj")
        self.assertEqual(info["input"]["faces"], 1000)
        self.assertEqual(info["options"]["target_vertices"], 300)

        remesh = obj_stats(job.result())
        self.assertGreater(len(remesh["faces"]), 0)
        self.assertTrue(all(len(f) == 4 for f in remesh["faces"]), "the remesh is quads only")
        self.assertGreater(remesh["vt"], 0, "the remesh has UVs")
        self.assertTrue(all("/" in c for f in remesh["faces"] for c in f), "faces reference vt")
        self.assertTrue(job.result("drc").startswith(b"DRACO"))
        base = obj_stats(job.base())
        self.assertTrue(base["faces"] and all(len(f) == 4 for f in base["faces"]))
        metrics = job.metrics()
        for key in ("vertices", "faces", "quad_only", "extraordinary_vertices", "scaled_jacobian",
                    "angle_deg", "hausdorff_over_diag", "genus"):
            self.assertIn(key, metrics)
        self.assertTrue(metrics["quad_only"])
        self.assertEqual(metrics["faces"], len(remesh["faces"]))

    def test_submit_bytes_and_draco(self):
        with open(models["knight.obj"], "rb") as f:
            job = self.client.submit(f.read(), **FAST)
        jobs = [job]
        if "knight.drc" in models:
            drc = self.client.submit(models["knight.drc"], **FAST)
            self.assertEqual(drc.info["input"]["format"], "drc")
            jobs.append(drc)
        for j in jobs:
            self.assertEqual(j.wait(timeout=60)["status"], "succeeded")

    def test_events_stream_until_the_end(self):
        job = self.client.submit(models["knight.obj"], **FAST)
        records = list(job.events())
        self.assertTrue(records)
        self.assertEqual(records[-1]["status"], "succeeded")
        self.assertEqual(job.info["status"], "succeeded")
        self.assertEqual(len({r["id"] for r in records}), 1)
        with self.assertRaises(qmap_client.NotFoundError):
            list(self.client.job("0" * 32).events())

    def test_remesh_writes_result_metrics_and_base(self):
        out = os.path.join(tmp, "knight-quads.drc")
        metrics_path = os.path.join(tmp, "knight-metrics.json")
        base_path = os.path.join(tmp, "knight-base.obj")
        metrics = self.client.remesh(models["knight.obj"], out, metrics_path=metrics_path,
                                     base_path=base_path, timeout=60, **FAST)
        with open(out, "rb") as f:
            self.assertTrue(f.read().startswith(b"DRACO"))
        self.assertTrue(os.path.getsize(metrics_path) > 0 and os.path.getsize(base_path) > 0)
        self.assertIn("scaled_jacobian", metrics)

    def test_bad_option_raises_with_the_server_code(self):
        with self.assertRaises(qmap_client.BadRequestError) as ctx:
            self.client.submit(models["knight.obj"], level=99)
        e = ctx.exception
        self.assertEqual(e.status, 400)
        self.assertEqual(e.code, "bad_option")
        self.assertIn("level", e.message)
        with self.assertRaises(qmap_client.BadRequestError) as ctx:
            self.client.submit(models["knight.obj"], no_such_option=1)
        self.assertIn("no_such_option", ctx.exception.message)

    def test_not_a_mesh_and_broken_mesh(self):
        with self.assertRaises(qmap_client.BadRequestError) as ctx:
            self.client.submit(b"\x00\x01 this is not a mesh \xff")
        self.assertEqual(ctx.exception.status, 415)
        with self.assertRaises(qmap_client.BadRequestError) as ctx:
            self.client.submit(b"v 0 0 0\nv 1 0 0\nf 1 2 7\n")
        self.assertIn(ctx.exception.status, (400, 422))

    def test_unknown_job(self):
        job = self.client.job("0" * 32)
        with self.assertRaises(qmap_client.NotFoundError) as ctx:
            job.status()
        self.assertEqual((ctx.exception.status, ctx.exception.code), (404, "not_found"))
        with self.assertRaises(qmap_client.NotFoundError):
            self.client.job("../../etc/passwd").status()

    def test_cancel_a_job(self):
        job = self.client.submit(os.path.join(DATA_DIR, "stanford-bunny.obj"))
        with self.assertRaises(qmap_client.ConflictError) as ctx:
            job.result()
        self.assertEqual(ctx.exception.code, "not_ready")
        answer = job.cancel()
        self.assertEqual(answer["status"], "cancelled")
        with self.assertRaises(qmap_client.JobError) as ctx:
            job.wait(timeout=20)
        self.assertEqual(ctx.exception.status, "cancelled")
        self.assertIsNone(job.cancel(), "a second DELETE removes the finished job")
        with self.assertRaises(qmap_client.NotFoundError):
            job.status()

    def test_wait_timeout(self):
        job = self.client.submit(os.path.join(DATA_DIR, "stanford-bunny.obj"))
        try:
            with self.assertRaises(qmap_client.WaitTimeoutError):
                job.wait(timeout=0.3)
        finally:
            job.cancel()

    def test_jobs_pages_through_the_cursor(self):
        ids = [self.client.submit(models["knight.obj"], **FAST).id for _ in range(3)]
        listed = [j.id for j in self.client.jobs(page_size=1, limit=3)]
        self.assertEqual(listed, list(reversed(ids)), "newest first, across pages")
        everything = [j.id for j in self.client.jobs(page_size=2)]
        for i in ids:
            self.assertIn(i, everything)
        for i in ids:
            self.client.job(i).wait(timeout=60)
        succeeded = [j.info["status"] for j in self.client.jobs(status="succeeded")]
        self.assertTrue(succeeded and set(succeeded) == {"succeeded"})


class AuthTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="qmap-auth-test-")
        keys = os.path.join(cls.tmp, "keys")
        with open(keys, "w") as f:
            f.write("# test keys\nkey-alice-0123456789 alice\nkey-bob-0123456789 bob\n")
        cls.server = Server(args=["--api-keys", keys], workers=1).start()

    @classmethod
    def tearDownClass(cls):
        cls.server.close()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_keys_are_required_and_jobs_are_private(self):
        anonymous = qmap_client.Client(self.server.url, api_key="")
        with self.assertRaises(qmap_client.AuthError) as ctx:
            anonymous.submit(models["knight.obj"])
        self.assertEqual((ctx.exception.status, ctx.exception.code), (401, "unauthorized"))
        with self.assertRaises(qmap_client.AuthError):
            qmap_client.Client(self.server.url, api_key="wrong").job("0" * 32).status()
        alice = qmap_client.Client(self.server.url, api_key="key-alice-0123456789")
        bob = qmap_client.Client(self.server.url, api_key="key-bob-0123456789")
        job = alice.submit(models["knight.obj"], **FAST)
        self.assertEqual(alice.job(job.id).status()["id"], job.id)
        with self.assertRaises(qmap_client.NotFoundError):
            bob.job(job.id).status()
        self.assertNotIn(job.id, [j.id for j in bob.jobs()])
        self.assertIn(job.id, [j.id for j in alice.jobs()])
        job.wait(timeout=60)


class LimitsTest(unittest.TestCase):
    """A server with one worker, a queue of one and a 1 MB upload limit."""

    @classmethod
    def setUpClass(cls):
        cls.server = Server(args=["--max-queued", "1", "--max-upload-mb", "1"], workers=1).start()

    @classmethod
    def tearDownClass(cls):
        cls.server.close()

    def test_upload_over_the_limit_is_413(self):
        client = qmap_client.Client(self.server.url, retries=0)
        with self.assertRaises(qmap_client.BadRequestError) as ctx:
            client.submit(b"v 0 0 0\n" * (2 * 1024 * 1024 // 8))
        self.assertEqual(ctx.exception.status, 413)

    def test_queue_full_is_429_with_retry_after(self):
        client = qmap_client.Client(self.server.url, retries=0)
        spot = os.path.join(DATA_DIR, "spot.obj")  # under the 1 MB limit, ~2 s of work
        jobs = [client.submit(spot)]
        try:
            deadline = time.monotonic() + 20
            while jobs[0].status()["status"] == "queued" and time.monotonic() < deadline:
                time.sleep(0.05)
            jobs.append(client.submit(spot))      # fills the queue of one
            with self.assertRaises(qmap_client.UnavailableError) as ctx:
                client.submit(spot)
            self.assertEqual(ctx.exception.status, 429)
            self.assertEqual(ctx.exception.code, "queue_full")
            self.assertGreater(ctx.exception.retry_after, 0)
        finally:
            for j in jobs:
                j.cancel()


if __name__ == "__main__":
    unittest.main()
