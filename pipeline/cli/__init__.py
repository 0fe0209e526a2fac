"""The robohm command line: the parser (parser.py), the console script (entry.py), the dispatch
(dispatch.py) and one thin handler module per command, each importing only what its command needs."""

from pipeline.cli.dispatch import main

__all__ = ["main"]
