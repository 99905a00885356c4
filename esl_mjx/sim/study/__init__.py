"""The sim study of issue 19: five labels on the arm, seeds, paired per-arm scores and their bootstrap.

``records`` (labels, per-arm records), ``study_file`` (``study.json``: schema, read, write, merge),
``bootstrap`` (the seed-level hierarchical bootstrap of paired differences), ``noise_match`` (the
feedback noise of the ``noise_control`` label, measured on the arm), ``evaluate`` (run directories ->
records on the held-out demo, every label with the same noise keys).
"""
