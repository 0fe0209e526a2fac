"""Controller program writers, parsers and verification."""
