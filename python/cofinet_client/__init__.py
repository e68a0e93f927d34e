"""Python client of the cofinet registration service: CoFiNet point-cloud registration over iceoryx2
shared memory.

>>> import numpy as np, cofinet_client
>>> r = cofinet_client.register(src, tgt, icp=True)      # doctest: +SKIP
>>> r.transform, r.confident, r.information               # doctest: +SKIP

``register`` uses one :class:`Client` per thread, connected on first use (and again after a lost
service); create a :class:`Client` for its own prefix or timeout.
"""

import threading

from ._client import CORRESPONDENCE_DTYPE, Client, Registration, Status
from ._wire import PROTOCOL_VERSION
from .errors import (
    ClientError,
    Disconnected,
    InputError,
    ProtocolError,
    Rejected,
    ServiceNotRunning,
    Timeout,
)
from .ply import read_ply

__all__ = [
    "CORRESPONDENCE_DTYPE",
    "PROTOCOL_VERSION",
    "Client",
    "ClientError",
    "Disconnected",
    "InputError",
    "ProtocolError",
    "Registration",
    "Rejected",
    "ServiceNotRunning",
    "Status",
    "Timeout",
    "read_ply",
    "register",
    "status",
]

_local = threading.local()


def _default() -> Client:
    c = getattr(_local, "client", None)
    if c is None:
        c = _local.client = Client()
    return c


def register(src, tgt, **options) -> Registration:
    """Registers ``src`` (N, 3) onto ``tgt`` (M, 3) with this thread's default client; see
    :meth:`Client.register` for the options."""
    return _default().register(src, tgt, **options)


def status() -> Status:
    """The service's status, through this thread's probe (:meth:`Client.probe`: it needs no client slot)."""
    c = getattr(_local, "probe", None)
    if c is None:
        c = _local.probe = Client.probe()
    return c.status()
