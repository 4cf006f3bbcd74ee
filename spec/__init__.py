"""What ISO 18646-2 and the plan say: models, units, compiler, validator, clause results.

Pure: no network, no simulator, no disk beyond reading the plan.
"""
