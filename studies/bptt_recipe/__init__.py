"""The BPTT-recipe study: why BPTT does not move the multi-task ESL's ridge warm start held out.

``step_probe`` (the training loss on fixed noise draws over the first updates of an optimiser from
the recipe's warm start), ``score_sensitivity`` (the validation Fréchet the recipe is chosen on,
under tiny random parameter moves), ``recipe_comparison`` (a recipe variant against the default,
fold by fold, from gathered records), ``report`` (the probes' tables); command lines
``python -m studies.bptt_recipe step-probe|score-sensitivity|compare``.
"""
