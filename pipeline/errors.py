"""Errors for bad pipeline inputs or outputs; the CLI prints one line, exit 2."""


class PipelineError(ValueError):
    """A pipeline argument, output path or stage configuration is invalid."""
