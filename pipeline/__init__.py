"""The foundation every phase stands on: errors, IO, logging, the config and its schema, typed
options, safe output folders, off-screen rendering, registries and the stage graph.

It imports no phase (reconstruction, mechanics, design, fabrication, report, studio) and no
top-level command (orthosis); tests/test_architecture.py checks it.
"""

__version__ = "0.1.0"
