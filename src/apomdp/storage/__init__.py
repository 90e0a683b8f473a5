"""Experiment results on disk: Parquet files per condition plus a JSON manifest; recordings.

See :mod:`apomdp.storage.results` for the layout. Needs the optional extra ``apomdp[report]``
(pyarrow) to read or write Parquet; importing the package does not.
:mod:`apomdp.storage.recordings` writes MCAP recordings for robot tools (``apomdp[robot]``),
:mod:`apomdp.storage.trial_recording` makes one of a stored trial.
"""
