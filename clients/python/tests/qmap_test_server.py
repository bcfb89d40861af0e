"""Starts the real qmap-server for the client tests.

The binary comes from $QMAP_SERVER (ctest sets it to the built target) or the
usual build folders; without one the tests that need it are skipped, with the
reason printed. Each server gets an ephemeral port and a temporary data dir.
"""

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))
PACKAGE_DIR = os.path.dirname(HERE)                  # clients/python
REPO = os.path.dirname(os.path.dirname(PACKAGE_DIR))
DATA_DIR = os.environ.get("QMAP_TEST_DATA_DIR") or os.path.join(REPO, "tests", "data")
CURL_DIR = os.path.join(REPO, "clients", "curl")
# ctest's SKIP_REGULAR_EXPRESSION looks for this when the server is not built.
NO_SERVER_MARK = "QMAP_CLIENT_TESTS_SKIPPED: no qmap-server binary"


def server_binary():
    env = os.environ.get("QMAP_SERVER")
    if env:
        return env if os.access(env, os.X_OK) else None
    for build in ("build", "build-client", "build-server"):
        for sub in ("server/qmap-server", "server/cli/qmap-server", "qmap-server"):
            path = os.path.join(REPO, build, sub)
            if os.access(path, os.X_OK):
                return path
    return None


def require_server():
    """unittest.SkipTest (with a visible reason) when there is no binary."""
    binary = server_binary()
    if not binary:
        print("%s (set QMAP_SERVER or build the qmap-server target)" % NO_SERVER_MARK,
              file=sys.stderr, flush=True)
        raise unittest.SkipTest("qmap-server is not built (set QMAP_SERVER)")
    return binary


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """A qmap-server process on 127.0.0.1:<free port> with its own data dir."""

    def __init__(self, binary=None, args=(), workers=2):
        self.binary = binary or require_server()
        self.tmp = tempfile.mkdtemp(prefix="qmap-client-test-")
        self.data_dir = os.path.join(self.tmp, "data")
        self.log_path = os.path.join(self.tmp, "server.log")
        self.args = list(args)
        self.workers = workers
        self.proc = None
        self.port = None

    @property
    def url(self):
        return "http://127.0.0.1:%d" % self.port

    def start(self, timeout=30):
        """Starts the server with --port 0 and reads the port it picked from
        its log line 'listening on http://HOST:PORT'."""
        log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(
            [self.binary, "--host", "127.0.0.1", "--port", "0", "--data-dir", self.data_dir,
             "--workers", str(self.workers)] + self.args,
            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        log.close()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            match = re.search(r"listening on http://[^\s:]+:(\d+)", self.log())
            if match:
                self.port = int(match.group(1))
                break
            if self.proc.poll() is not None:
                raise RuntimeError("qmap-server exited at start:\n%s" % self.log())
            time.sleep(0.05)
        while self.port and time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(self.url + "/healthz", timeout=1) as r:
                    if r.status == 200:
                        return self
            except OSError:
                time.sleep(0.05)
        self.stop()
        raise RuntimeError("qmap-server did not answer /healthz in %d s:\n%s" % (timeout, self.log()))

    def log(self):
        try:
            with open(self.log_path, errors="replace") as f:
                return f.read()[-4000:]
        except OSError:
            return ""

    def stop(self):
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc = None

    def close(self):
        self.stop()
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()


def off_to_obj(off_path, obj_path):
    """Writes an OFF mesh as OBJ (the API takes OBJ and Draco)."""
    with open(off_path) as f:
        tokens = [t for line in f for t in line.split("#", 1)[0].split()]
    if tokens[0] != "OFF":
        raise ValueError("not an OFF file: %s" % off_path)
    nv, nf = int(tokens[1]), int(tokens[2])
    pos = 4
    lines = []
    for _ in range(nv):
        lines.append("v %s %s %s" % tuple(tokens[pos:pos + 3]))
        pos += 3
    for _ in range(nf):
        n = int(tokens[pos])
        idx = [str(int(i) + 1) for i in tokens[pos + 1:pos + 1 + n]]
        lines.append("f " + " ".join(idx))
        pos += 1 + n
    with open(obj_path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return obj_path


def make_models(folder):
    """Small models for the tests: knight.obj (from decimated-knight.off),
    knight.drc (draco_encoder, when installed) and suzanne.obj."""
    os.makedirs(folder, exist_ok=True)
    models = {"knight.obj": off_to_obj(os.path.join(DATA_DIR, "decimated-knight.off"),
                                       os.path.join(folder, "knight.obj"))}
    shutil.copy(os.path.join(DATA_DIR, "spot.obj"), os.path.join(folder, "spot.obj"))
    models["spot.obj"] = os.path.join(folder, "spot.obj")
    encoder = shutil.which("draco_encoder")
    if encoder:
        drc = os.path.join(folder, "knight.drc")
        subprocess.run([encoder, "-i", models["knight.obj"], "-o", drc, "-qp", "0"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        models["knight.drc"] = drc
    return models


def client_env(url, api_key=None):
    """Environment for running the CLI or the curl scripts against a server."""
    env = dict(os.environ)
    env["QMAP_URL"] = url
    env.pop("QMAP_API_KEY", None)
    if api_key:
        env["QMAP_API_KEY"] = api_key
    env["PYTHONPATH"] = PACKAGE_DIR + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def start_module(prefix):
    """The shared fixture of a test module: a temporary folder with the small
    models and a started server. Returns (server, models, tmp)."""
    require_server()
    tmp = tempfile.mkdtemp(prefix=prefix)
    models = make_models(os.path.join(tmp, "models"))
    return Server().start(), models, tmp


def stop_module(server, tmp):
    """Undoes start_module (either argument may be None)."""
    if server:
        server.close()
    if tmp:
        shutil.rmtree(tmp, ignore_errors=True)
