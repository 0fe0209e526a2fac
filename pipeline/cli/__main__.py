"""python -m pipeline.cli: robohm, as the console script runs it."""

from pipeline.cli.entry import console

console()
