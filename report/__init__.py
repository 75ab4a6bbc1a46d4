"""The report's figures and tables, drawn from the stages' outputs (``orthosis figure ...``,
workflow/rules/report.smk); one module per stage it reports on, :mod:`report.cli` the command.
It reads stage outputs and imports the phases below it; no stage imports it."""
