"""The one small error tree of aerospline.

Messages follow one style: ``<field>: <what it must be>, got <value>``.
"""


class AerosplineError(Exception):
    """Base class of every error aerospline raises on purpose."""


class InputError(AerosplineError, ValueError):
    """A malformed request: wrong shape, NaN, out of range, unknown key."""


class InfeasibleError(AerosplineError):
    """A well-formed request that cannot be met (budget too short, no path, limit exceeded)."""


class AerosplineWarning(UserWarning):
    """Base class of aerospline's warnings (degraded results, never silent clipping)."""


class FidelityWarning(AerosplineWarning):
    """A fitted or subdivided curve deviates from its source more than asked."""

