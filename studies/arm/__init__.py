"""The arm study: five labels on the simulated Panda, seeds, paired per-arm scores and their bootstrap.

On one held-out demo, under joint noise: the end-to-end ESL (``train.sim --init-run``) against the
kinematic ESL it started from, a kinematic ESL trained with the feedback noise the arm causes
(``noise_control``, equal gradient steps), FF and FF + Ens; every label with the same noise keys.

``config`` (the LASA runs of the labels), ``records`` (labels, per-arm records), ``study_file``
(``study.json``: schema, read, write, merge), ``bootstrap`` (the seed-level hierarchical bootstrap
of paired differences), ``noise_match`` (the feedback noise of ``noise_control``, measured on the
arm), ``control`` (the control's measurement and training from run folders), ``scoring`` (run
directories -> records on the held-out demo), ``report`` (the Markdown report); command lines
``python -m studies.arm train|evaluate|merge|report`` (``train.py``, ``evaluate.py``); ``gpu.sh``,
the study in one GPU call.
"""
