"""The demo: one account per role and a simulated study (paper Table VIII) with a trained,
active model, seeded by ``make run``.

May import: everything below the app (the domains, runtime, formats, db, sim, core).
"""
