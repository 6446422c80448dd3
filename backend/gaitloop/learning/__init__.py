"""Learning: from stored ratings to a model the trials use. Training data from the database, the
``train_model`` and ``evaluate`` jobs (Tables III–V), and model versions (list, inspect,
activate exactly one).

May import: core, sim, db, formats, runtime, web and the other domains (never api, viz, demo, cli).
"""
