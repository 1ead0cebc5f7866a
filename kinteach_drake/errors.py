"""Exceptions of kinteach_drake.

Bad input raises ``ValueError`` naming the argument and the fix. Failures that
are not a bad argument (an infeasible optimisation, a solver failure) raise a
subclass of :class:`KinteachError`. The ``kinteach`` command turns both into
exit code 2 and a one-line message.
"""


class KinteachError(RuntimeError):
    """Base class of the package's own non-argument errors."""
