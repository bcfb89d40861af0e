"""Exceptions raised by the qmap client.

Every exception derives from :class:`QmapError`. Errors answered by the server
carry its HTTP status and the ``{"error": {"code", "message"}}`` body it sent.
"""


class QmapError(Exception):
    """Base class of every error raised by qmap_client."""


class ApiError(QmapError):
    """The server answered with an error status.

    Attributes: ``status`` (HTTP status code), ``code`` (the server's error
    code, e.g. ``bad_option``), ``message`` (the server's message),
    ``retry_after`` (seconds, from a ``Retry-After`` header, or None).
    """

    def __init__(self, status, code, message, retry_after=None):
        self.status = status
        self.code = code
        self.message = message
        self.retry_after = retry_after
        super().__init__("HTTP %d %s: %s" % (status, code, message))


class BadRequestError(ApiError):
    """400, 413, 415 or 422: the options or the mesh were refused."""


class AuthError(ApiError):
    """401: no API key, or a key the server does not know."""


class NotFoundError(ApiError):
    """404: no such job (or the job belongs to another API key)."""


class ConflictError(ApiError):
    """409: the job has not finished, so its result is not there yet."""


class UnavailableError(ApiError):
    """429 or 503 (queue full, shutting down) or another 5xx, after the retries."""


class ConnectionFailedError(QmapError):
    """The server could not be reached (after the retries), or the connection
    broke at a point where repeating the request would not be safe."""


class JobError(QmapError):
    """A job ended without a result: it failed, or it was cancelled.

    Attributes: ``job_id``, ``status`` ("failed" or "cancelled"), ``code`` and
    ``message`` (the job's error, when the server gave one), ``info`` (the last
    job record).
    """

    def __init__(self, job_id, status, code=None, message=None, info=None):
        self.job_id = job_id
        self.status = status
        self.code = code
        self.message = message
        self.info = info or {}
        text = "job %s %s" % (job_id, status)
        if code or message:
            text += ": %s%s" % (code + ": " if code else "", message or "")
        super().__init__(text)


class WaitTimeoutError(QmapError, TimeoutError):
    """Job.wait() gave up before the job ended (the job keeps running)."""


def api_error(status, code, message, retry_after=None):
    """The ApiError subclass that fits an HTTP status."""
    if status == 401 or status == 403:
        cls = AuthError
    elif status == 404:
        cls = NotFoundError
    elif status == 409:
        cls = ConflictError
    elif status == 429 or status >= 500:
        cls = UnavailableError
    elif 400 <= status < 500:
        cls = BadRequestError
    else:
        cls = ApiError
    return cls(status, code, message, retry_after)
