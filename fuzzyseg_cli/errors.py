"""The package's one error class. The CLI prints it as one line and exits non-zero."""


class FuzzysegError(Exception):
    """Anything a user can cause: bad input files, unknown topics, bad parameters."""
