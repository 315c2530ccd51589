"""The batched engine: many runs of one scenario advanced together (issue 5).

``entries`` is its algebra (one array per matrix entry); ``batch`` advances
truth, sensors and filter of a chunk of runs; ``montecarlo`` drives chunks,
workers and the statistics.
"""
