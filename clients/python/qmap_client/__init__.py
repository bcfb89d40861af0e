"""Python client for the qmap quad-remeshing service (standard library only).

See clients/README.md for the API, the command line (``python3 -m qmap_client``)
and the exit codes.
"""

from ._version import __version__
from .client import DEFAULT_URL, OPTION_NAMES, TERMINAL_STATES, Client, Job, is_draco
from .errors import (ApiError, AuthError, BadRequestError, ConflictError, ConnectionFailedError,
                     JobError, NotFoundError, QmapError, UnavailableError, WaitTimeoutError)

__all__ = [
    "__version__", "Client", "Job", "DEFAULT_URL", "OPTION_NAMES", "TERMINAL_STATES", "is_draco",
    "QmapError", "ApiError", "BadRequestError", "AuthError", "NotFoundError", "ConflictError",
    "UnavailableError", "ConnectionFailedError", "JobError", "WaitTimeoutError",
]
