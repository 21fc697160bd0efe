"""The project's user-facing error type: the CLI prints these as one line, never a traceback."""


class UnimateError(Exception):
    """Base of every error caused by bad input (files, configs, prompts, shapes)."""
