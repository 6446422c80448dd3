"""Live trials: the closed loop in the clinic. Starting a trial, the ✓/✗/? answers, applying a
change, ratings and the stop; the engine that turns device samples into a steady-state
measurement and a recommendation; recommenders built from stored model versions; the trial as a
client draws it; replaying logged trials under another model; device ingest.

Modules: ``actions`` (units of work on a trial), ``engine``, ``recommenders``, ``view``,
``replay``, ``device_ingest`` (a robot adapter's samples and settings), ``schemas``,
``endpoints`` (``/trials``) and ``device_endpoints`` (``/devices``).

May import: core, sim, db, formats, runtime, web and the other domains (never api, viz, demo, cli).
"""
