"""The error a user can cause through configuration, below every module that raises it."""


class ConfigError(ValueError):
    """A user-facing configuration problem; its message is one line."""
