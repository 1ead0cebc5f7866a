"""Exceptions of kinteach_drake.

Bad input raises ``ValueError`` naming the argument and the fix. Failures that
are not a bad argument (an infeasible optimisation, a solver failure) raise a
subclass of :class:`KinteachError`. The ``kinteach`` command turns both into
exit code 2 and a one-line message.
"""


class KinteachError(RuntimeError):
    """Base class of the package's own non-argument errors."""


def as_option_error(error: ValueError, option_of: dict) -> ValueError:
    """The ``ValueError`` of a parameter field (``"field: ..."``) worded for
    the command line: the field name replaced by its option (``option_of``:
    field → ``--option``), so the message names what the user typed."""
    message = str(error)
    for field, option in option_of.items():
        if message.startswith(field + ":"):
            return ValueError(option + message[len(field):])
    return ValueError(message)
