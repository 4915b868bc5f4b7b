"""Package exceptions.

``InputError`` is a bad input (a value out of range, an unknown key, an unreadable file):
the command line turns it into one line on stderr and exit code 2. Its message always
names the field and the allowed range.
"""

__all__ = ["InputError", "PreformError"]


class PreformError(Exception):
    """Base class of every error raised by dolfinx_preform."""


class InputError(PreformError, ValueError):
    """A bad input; the message names the field and the allowed range."""

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")

    def __reduce__(self):  # picklable, so that MPI ranks can share the error
        return (type(self), (self.field, self.message))
