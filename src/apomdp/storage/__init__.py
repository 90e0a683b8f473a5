"""Experiment results on disk: Parquet files per condition plus a JSON manifest.

See :mod:`apomdp.storage.results` for the layout. Needs the optional extra ``apomdp[report]``
(pyarrow) to read or write Parquet; importing the package does not.
"""
