"""Error types that name the problem, so the command line can print one clear line."""


class RigError(Exception):
    """Base class of every error the rig reports to a user without a traceback."""


class ParameterError(RigError, ValueError):
    """An unknown, missing or non-physical parameter (names the parameter and the rule)."""


class BagError(RigError):
    """A bag that does not exist, is truncated, or lacks a required topic."""


class InputError(RigError, ValueError):
    """A non-finite or malformed input value reaching a core (for example NaN voltage)."""
