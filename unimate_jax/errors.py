"""The project's user-facing error types: the CLI prints these as one line, never a traceback."""


class UnimateError(Exception):
    """Base of every error caused by bad input (files, configs, prompts, shapes)."""


class ConfigError(UnimateError, ValueError):
    """A bad config: a file that does not exist or cannot be imported, an unknown key or variant
    token, or an impossible value. The one config error of the project (config loading, the
    model/train/data/mesh sections and their variants all raise it)."""
