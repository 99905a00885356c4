"""The held-out floor study: what the demos alone allow on a held-out demo, no model.

``references`` (per leave-one-out fold: the best two-demo mixture chosen with the held-out demo, the
nearest and the mean training demo, and the start-conditioned no-model predictors); command line
``python -m studies.heldout_floor`` writes the floor file that ``eval.protocols --floor`` and
``eval.table_multi --floor`` read (:mod:`esl_mjx.report.heldout_floor`).
"""
