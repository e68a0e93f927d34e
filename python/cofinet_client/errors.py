"""The errors a registration can end in (the Rust client's `ClientError`, one class each)."""


class ClientError(Exception):
    """Base of every error of this package."""


class InputError(ClientError, ValueError):
    """The request could not be built from the arguments (nothing was sent)."""


class ServiceNotRunning(ClientError):
    """No service serves this prefix: start ``cofinet-service`` (or ``cofinet-client status`` to check)."""

    def __init__(self, service: str):
        super().__init__(f"no cofinet service is running on {service}")
        self.service = service


class Timeout(ClientError):
    """No answer within the client's timeout."""

    def __init__(self, service: str, after: float):
        super().__init__(f"no answer from {service} within {after:g} s")
        self.service = service
        self.after = after


class Disconnected(ClientError):
    """The service went away while the request was in flight."""

    def __init__(self, service: str):
        super().__init__(f"{service} went away before answering")
        self.service = service


class Rejected(ClientError):
    """The service answered with an error status (``code``: ``invalid_input``, ``too_large``, ``busy``,
    ``deadline_exceeded``, ``version_mismatch``, ``internal``)."""

    def __init__(self, code: str, message: str, request_id: int):
        super().__init__(f"request {request_id} rejected ({code}): {message}")
        self.code = code
        self.message = message
        self.request_id = request_id


class ProtocolError(ClientError):
    """The service's answer does not follow the protocol (another version, a wrong id)."""
