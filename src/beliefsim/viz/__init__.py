"""Views of records: figures (matplotlib), the pygame animation and its export.

Everything here reads run records (or Monte Carlo records) only; nothing
imports the simulator or the filters.
"""
