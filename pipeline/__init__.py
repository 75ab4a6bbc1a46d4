"""Workflow glue: config schema, command-line entry, shared IO and logging."""

__version__ = "0.1.0"
