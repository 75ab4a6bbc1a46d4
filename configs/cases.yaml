# Many patients in one run: the rows of the case sheet, each on top of the keys below (the keys a
# single-case config takes, except case and input, which the sheet's columns give).
cases: configs/cases.tsv
