"""The qmap HTTP API (proto/openapi.yaml) as Python objects.

    from qmap_client import Client
    client = Client("http://127.0.0.1:8080", api_key=None)
    job = client.submit("bunny.obj", target_vertices=5000)
    job.wait(progress=lambda info: print(info["stage"], info["progress"]))
    open("bunny-quads.obj", "wb").write(job.result())
    print(job.metrics()["scaled_jacobian"]["median"])

Standard library only. One connection per request, so a Client can be shared
between threads.
"""

import email.utils
import http.client
import json
import os
import random
import socket
import ssl
import time
import urllib.parse

from . import errors

DEFAULT_URL = "http://127.0.0.1:8080"
TERMINAL_STATES = ("succeeded", "failed", "cancelled")
RESULT_FORMATS = ("obj", "drc")
# The core's option names (core/include/qmap/remesh.h), as the server takes them.
OPTION_NAMES = ("base_quads", "max_extraordinary", "base_tolerance", "extraordinary_goal",
                "target_vertices", "level", "feature_angle", "keyframe_distance")
DRACO_MAGIC = b"DRACO"

from ._version import __version__ as _version


def is_draco(data, name=None):
    """True when the bytes are a Draco file (they start with ``DRACO``), or,
    with no bytes to look at, when the name ends in ``.drc``."""
    if data:
        return bytes(data[:5]) == DRACO_MAGIC
    return bool(name) and str(name).lower().endswith(".drc")


def _option_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _parse_retry_after(value):
    """Seconds from a Retry-After header (delta-seconds or an HTTP date)."""
    if not value:
        return None
    value = value.strip()
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    if when is None:
        return None
    return max(0.0, when.timestamp() - time.time())


class Response:
    """Status, headers (lower-case names) and body of one HTTP exchange."""

    def __init__(self, status, headers, body):
        self.status = status
        self.headers = headers
        self.body = body

    def json(self):
        try:
            return json.loads(self.body.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise errors.QmapError("the server sent a body that is not JSON (HTTP %d): %s"
                                   % (self.status, e))


class Client:
    """A connection to a qmap server.

    url: the server's base URL (default ``$QMAP_URL`` or http://127.0.0.1:8080);
    a path in it (``https://host/qmap``) is kept as a prefix, for servers behind
    a reverse proxy.
    api_key: sent as ``Authorization: Bearer KEY`` (default ``$QMAP_API_KEY``).
    timeout: seconds for connecting and for each socket read or write.
    retries: how many times a request is repeated after a network failure or a
    429/502/503/504 answer, waiting ``backoff * 2**attempt`` seconds (with
    jitter, at most ``max_backoff``) or what ``Retry-After`` asks. GET is
    repeated on any network failure; POST and DELETE only when the connection
    could not be opened (so the server never saw the request) or the server
    answered 429/503 (so it refused the request).
    """

    def __init__(self, url=None, api_key=None, timeout=60.0, retries=5, backoff=0.5,
                 max_backoff=10.0, max_retry_after=120.0):
        url = url or os.environ.get("QMAP_URL") or DEFAULT_URL
        if "://" not in url:
            url = "http://" + url
        parts = urllib.parse.urlsplit(url)
        if parts.scheme not in ("http", "https"):
            raise ValueError("qmap server URL must be http:// or https://, got %r" % url)
        if not parts.hostname:
            raise ValueError("qmap server URL has no host: %r" % url)
        self.url = url.rstrip("/")
        self._scheme = parts.scheme
        self._host = parts.hostname
        self._port = parts.port
        self._prefix = parts.path.rstrip("/")
        if api_key is None:
            api_key = os.environ.get("QMAP_API_KEY") or None
        self.api_key = api_key
        self.timeout = timeout
        self.retries = max(0, int(retries))
        self.backoff = backoff
        self.max_backoff = max_backoff
        self.max_retry_after = max_retry_after
        self._ssl_context = ssl.create_default_context() if self._scheme == "https" else None

    def __repr__(self):
        return "Client(%r%s)" % (self.url, ", api_key=..." if self.api_key else "")

    # -- transport ---------------------------------------------------------

    def _connection(self):
        if self._scheme == "https":
            return http.client.HTTPSConnection(self._host, self._port, timeout=self.timeout,
                                               context=self._ssl_context)
        return http.client.HTTPConnection(self._host, self._port, timeout=self.timeout)

    def _delay(self, attempt, retry_after=None):
        if retry_after is not None:
            return min(retry_after, self.max_retry_after)
        base = min(self.max_backoff, self.backoff * (2 ** attempt))
        return base * (0.5 + random.random() / 2)

    def request(self, method, path, query=None, body=None, headers=None):
        """One API request with the retry policy above; returns a Response
        (any status: callers decide what is an error)."""
        target = self._prefix + path
        if query:
            pairs = [(k, _option_value(v)) for k, v in query.items() if v is not None]
            if pairs:
                target += "?" + urllib.parse.urlencode(pairs)
        hdrs = {"User-Agent": "qmap-client/%s" % _version, "Accept": "application/json, */*"}
        if self.api_key:
            hdrs["Authorization"] = "Bearer " + self.api_key
        if headers:
            hdrs.update(headers)
        if body is not None:
            hdrs["Content-Length"] = str(len(body))
        idempotent = method in ("GET", "HEAD")
        last_error = None
        for attempt in range(self.retries + 1):
            conn = self._connection()
            try:
                try:
                    conn.connect()
                except ssl.SSLError as e:
                    # A certificate or protocol problem does not go away by waiting.
                    raise errors.ConnectionFailedError(
                        "TLS with %s failed: %s (for a private CA, set SSL_CERT_FILE=ca.pem)"
                        % (self.url, _describe(e)))
                except (OSError, http.client.HTTPException) as e:
                    # Nothing was sent: safe to repeat whatever the method.
                    last_error = e
                    if attempt < self.retries:
                        time.sleep(self._delay(attempt))
                        continue
                    break
                try:
                    response = self._exchange(conn, method, target, body, hdrs)
                except (OSError, http.client.HTTPException) as e:
                    last_error = e
                    if idempotent and attempt < self.retries:
                        time.sleep(self._delay(attempt))
                        continue
                    if idempotent:
                        break
                    raise errors.ConnectionFailedError(
                        "connection to %s broke during %s %s (%s); not repeated, since the "
                        "server may have accepted it" % (self.url, method, path, _describe(e)))
            finally:
                conn.close()
            status = response.status
            retryable = status in (429, 503) or (idempotent and status in (502, 504))
            if retryable and attempt < self.retries:
                time.sleep(self._delay(attempt, _parse_retry_after(response.headers.get("retry-after"))))
                continue
            return response
        raise errors.ConnectionFailedError(
            "cannot reach the qmap server at %s (%s) after %d attempt%s"
            % (self.url, _describe(last_error), self.retries + 1, "" if self.retries == 0 else "s"))

    @staticmethod
    def _exchange(conn, method, target, body, headers):
        try:
            conn.request(method, target, body=body, headers=headers)
        except (BrokenPipeError, ConnectionResetError):
            # The server may have answered early (413 before reading the whole
            # body) and closed: read that answer if it is there.
            if body is None:
                raise
        resp = conn.getresponse()
        data = resp.read()
        return Response(resp.status, {k.lower(): v for k, v in resp.getheaders()}, data)

    def _checked(self, response):
        if response.status < 400:
            return response
        code, message = "http_%d" % response.status, response.body.decode("utf-8", "replace").strip()
        try:
            err = json.loads(response.body.decode("utf-8")).get("error") or {}
            code = err.get("code") or code
            message = err.get("message") or message
        except (UnicodeDecodeError, ValueError, AttributeError):
            pass
        if not message:
            message = http.client.responses.get(response.status, "error")
        raise errors.api_error(response.status, code, message,
                               _parse_retry_after(response.headers.get("retry-after")))

    def _get_json(self, path, query=None):
        return self._checked(self.request("GET", path, query)).json()

    # -- API ----------------------------------------------------------------

    def health(self):
        """True when GET /healthz answers 2xx."""
        try:
            return self.request("GET", "/healthz").status < 300
        except errors.ConnectionFailedError:
            return False

    def ready(self):
        """True when GET /readyz answers 2xx (the server accepts work)."""
        try:
            return self.request("GET", "/readyz").status < 300
        except errors.ConnectionFailedError:
            return False

    def submit(self, mesh, **options):
        """Uploads a mesh and queues a remesh job; returns its Job.

        mesh: a path (str or os.PathLike) to an OBJ or Draco file, or the
        file's bytes. Options are the server's (``base_quads``,
        ``max_extraordinary``, ``base_tolerance``, ``extraordinary_goal``,
        ``target_vertices``, ``level``, ``feature_angle``,
        ``keyframe_distance``); None values are
        left out. The server checks them: a bad one raises BadRequestError
        with code ``bad_option`` naming it.
        """
        name = None
        if isinstance(mesh, (bytes, bytearray, memoryview)):
            data = bytes(mesh)
        else:
            name = os.fspath(mesh)
            with open(name, "rb") as f:
                data = f.read()
        content_type = "application/octet-stream" if is_draco(data, name) else "text/plain"
        response = self._checked(self.request("POST", "/v1/jobs", query=options, body=data,
                                              headers={"Content-Type": content_type}))
        info = response.json()
        return Job(self, info["id"], info)

    def job(self, job_id):
        """The Job with this id (no request is made)."""
        return Job(self, job_id)

    def jobs(self, status=None, limit=None, page_size=None):
        """Iterates over the caller's jobs, newest first, following the
        server's pagination cursor. status: only jobs in this state; limit:
        stop after this many (None: all); page_size: jobs per request."""
        if page_size is None:
            page_size = min(limit, 100) if limit else 100
        cursor = None
        count = 0
        while True:
            page = self._get_json("/v1/jobs", {"status": status, "limit": page_size,
                                               "cursor": cursor})
            items = _page_items(page)
            for info in items:
                if limit is not None and count >= limit:
                    return
                count += 1
                yield Job(self, info["id"], info)
            cursor = _page_cursor(page)
            if not cursor or not items or (limit is not None and count >= limit):
                return

    def remesh(self, mesh, out_path, format=None, metrics_path=None, base_path=None,
               progress=None, timeout=None, **options):
        """Submits, waits and writes the remesh to out_path (format from
        ``format`` or out_path's extension: .drc for Draco, else OBJ); also the
        metrics JSON and the base domain OBJ when their paths are given.
        Returns the metrics dict. Raises JobError if the job fails."""
        fmt = format or ("drc" if str(out_path).lower().endswith(".drc") else "obj")
        job = self.submit(mesh, **options)
        try:
            job.wait(progress=progress, timeout=timeout)
        except KeyboardInterrupt:
            try:
                job.cancel()
            except errors.QmapError:
                pass
            raise
        write_atomic(out_path, job.result(fmt))
        metrics = job.metrics()
        if metrics_path:
            write_atomic(metrics_path, (json.dumps(metrics, indent=2) + "\n").encode())
        if base_path:
            write_atomic(base_path, job.base())
        return metrics


class Job:
    """One remesh job on the server. ``info`` is the job record (a dict as in
    GET /v1/jobs/{id}) from the last request that returned it."""

    def __init__(self, client, job_id, info=None):
        self.client = client
        self.id = str(job_id)
        self.info = info or {}

    def __repr__(self):
        return "Job(%r, status=%r)" % (self.id, self.info.get("status"))

    @property
    def _path(self):
        return "/v1/jobs/" + urllib.parse.quote(self.id, safe="")

    def status(self):
        """Fetches and returns the job record: id, status (queued, running,
        succeeded, failed, cancelled), stage, progress (0..1), times, options,
        input, error, links."""
        self.info = self.client._get_json(self._path)
        return self.info

    def wait(self, progress=None, timeout=None, poll_interval=0.2, max_poll_interval=2.0):
        """Polls until the job ends; returns its record when it succeeded.
        progress(info) is called after each poll. Raises JobError when the
        job failed or was cancelled, WaitTimeoutError after ``timeout`` seconds
        (the job goes on)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        interval = poll_interval
        while True:
            info = self.status()
            if progress is not None:
                progress(info)
            state = info.get("status")
            if state == "succeeded":
                return info
            if state in ("failed", "cancelled"):
                err = info.get("error") or {}
                raise errors.JobError(self.id, state, err.get("code"), err.get("message"), info)
            if deadline is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise errors.WaitTimeoutError(
                        "job %s still %s after %g s" % (self.id, state, timeout))
                time.sleep(min(interval, left))
            else:
                time.sleep(interval)
            interval = min(max_poll_interval, interval * 1.5)

    def events(self):
        """Follows GET /v1/jobs/{id}/events (server-sent events): yields the
        job record each time it changes, the last one when the job has ended,
        then stops (also when the server shuts down or the stream breaks;
        fall back on wait() or status() then)."""
        client = self.client
        headers = {"Accept": "text/event-stream",
                   "User-Agent": "qmap-client/%s" % _version}
        if client.api_key:
            headers["Authorization"] = "Bearer " + client.api_key
        conn = client._connection()
        try:
            try:
                conn.request("GET", client._prefix + self._path + "/events", headers=headers)
                resp = conn.getresponse()
            except (OSError, http.client.HTTPException) as e:
                raise errors.ConnectionFailedError(
                    "cannot follow the events of job %s at %s (%s)" % (self.id, client.url, _describe(e)))
            if resp.status >= 400:
                client._checked(Response(resp.status, {k.lower(): v for k, v in resp.getheaders()},
                                         resp.read()))
            event, data = "message", []
            while True:
                try:
                    raw = resp.readline()
                except (OSError, http.client.HTTPException):
                    return
                if not raw:
                    return
                line = raw.decode("utf-8", "replace").rstrip("\r\n")
                if line.startswith(":"):
                    continue  # keep-alive comment
                if line:
                    field, _, value = line.partition(":")
                    value = value[1:] if value.startswith(" ") else value
                    if field == "event":
                        event = value
                    elif field == "data":
                        data.append(value)
                    continue
                # A blank line ends one event.
                if event == "shutdown":
                    return
                if data:
                    try:
                        info = json.loads("\n".join(data))
                    except ValueError:
                        info = None
                    if isinstance(info, dict) and info.get("id"):
                        self.info = info
                        yield info
                        if event == "end" or info.get("status") in TERMINAL_STATES:
                            return
                event, data = "message", []
        finally:
            conn.close()

    def result(self, format="obj"):
        """The remesh with UVs, as bytes: OBJ (quads and vt) or Draco ("drc").
        ConflictError while the job has not succeeded."""
        if format not in RESULT_FORMATS:
            raise ValueError("format must be one of %s, got %r" % (", ".join(RESULT_FORMATS), format))
        return self.client._checked(
            self.client.request("GET", self._path + "/result", {"format": format})).body

    def base(self):
        """The base domain (OBJ bytes)."""
        return self.client._checked(self.client.request("GET", self._path + "/base")).body

    def metrics(self):
        """The metrics JSON of the remesh (proto/metrics.schema.json) as a dict."""
        return self.client._get_json(self._path + "/metrics")

    def cancel(self):
        """Cancels a queued or running job, or deletes a finished one and its
        files. Returns the server's answer (a dict) or None when it had no body."""
        response = self.client._checked(self.client.request("DELETE", self._path))
        if response.body.strip():
            try:
                data = response.json()
            except errors.QmapError:
                return None
            if isinstance(data, dict) and data.get("id") == self.id:
                self.info = data
            return data
        return None


def _page_items(page):
    if isinstance(page, list):
        return page
    for key in ("jobs", "items", "data"):
        if isinstance(page.get(key), list):
            return page[key]
    return []


def _page_cursor(page):
    if isinstance(page, list):
        return None
    for key in ("next_cursor", "cursor", "next"):
        if page.get(key):
            return page[key]
    return None


def _describe(e):
    if e is None:
        return "no answer"
    if isinstance(e, socket.timeout):
        return "timed out"
    text = str(e) or type(e).__name__
    return text


def write_atomic(path, data):
    """Writes bytes to path through a temporary file and a rename, so a
    reader never sees half a file."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    tmp = os.path.join(directory, ".%s.%d.part" % (os.path.basename(path), os.getpid()))
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
