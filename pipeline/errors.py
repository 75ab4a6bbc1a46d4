"""The one exception type users see.

Every bad input raises :class:`InputError` with a single-line message that
names the file, key or value and says what would be accepted.  The command
line prints it as ``error: <message>`` and exits with status 2.
"""


class InputError(ValueError):
    """Bad user input (config value, file, photos); message is one line."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))
