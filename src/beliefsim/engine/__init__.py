"""The batched engine: many runs of one scenario advanced together.

``draws`` gives each run's noise from its own streams; ``batch`` advances the
truth, the sensors and the KF/EKF of a chunk (one array per matrix entry,
``beliefsim.entries``), ``ukf_batch`` the UKF (stacked sigma points); ``fast``
with ``_kernel``, ``_kernel_lti``, ``_kernel_dd``, ``_vmath`` and ``_noise`` is the
compiled path; ``chunks`` the statistics every path forms the same way;
``driver`` runs the chunks on one or several processes or a Dask cluster and
builds the Monte Carlo result.
"""
