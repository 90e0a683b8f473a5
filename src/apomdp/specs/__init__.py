"""Experiment specs shipped with the package (package data).

- ``paper.toml``: the paper's simulated evaluation, Table 1 (reduced scenario, QMDP and SARSOP,
  SVR / ISVR / MSVR, ``t_c`` 1 and 20, 1000 trials x 100 iterations) and Fig. 7 (full
  scenario, QMDP ISVR, 100 trials x 1000 iterations, ``t_c`` 200 and 1).
- ``population.toml``: beyond the paper, a population prior fit from earlier users (``pooled``,
  ``mixture``) against the paper's flat prior and an oracle, users arriving in waves (the
  report's "Learning across users" section). Run it with ``apomdp run`` on the file.

Load them with :func:`apomdp.config.spec.paper_spec` or
:func:`apomdp.config.spec.packaged_spec_text`.
"""
