"""The top floor: the ``orthosis`` command line (:mod:`orthosis.cli`), which registers every
stage's command.  Every phase stands below it; nothing imports it."""
