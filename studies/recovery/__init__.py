"""Recovery and generalisation together: the ridge ESL fitted with corrective training data, every
choice made by inner folds (docs/recovery.md registers the recipes and the rule).

    python -m studies.recovery run --shape S --folds 0,1,2,3,4,5,6 --out docs/data/recovery/S.json
    python -m studies.recovery runs --sweep DIR --out docs/data/recovery/pipeline.json
    python -m studies.recovery rescore docs/data/recovery/S.json --folds 0,3,6 --out docs/data/recovery/steps_S.json
    python -m studies.recovery report docs/data/recovery/*.json
    python -m studies.recovery table SWEEP_SUMMARY.json TEMPLATES.json FF_RECORDS.json... [--leave-out G,J,N,S,C,L]
"""
