"""Job folders, the stage runner, the CLI and reports."""

__version__ = "0.1.0"
