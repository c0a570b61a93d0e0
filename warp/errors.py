"""Errors for bad warp inputs (models, clouds, demos); the CLI prints one line, exit 2."""


class WarpError(ValueError):
    """A model / cloud / demo file or argument is invalid."""
