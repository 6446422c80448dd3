"""Study data: what a data collection stores. Subjects (pseudonymous codes, body data, safety
bounds, IPG), sessions and their conditions, the data-collection protocol planned for a subject
(paper Table VIII), recordings (upload, parse, features), blinded per-phase ratings, saved
channel maps, the virtual patient of a session, and bringing a study collected elsewhere in
(manifest or gaitloop data package).

Each resource has its service module, ``*_schemas`` (request/response bodies) and
``*_endpoints`` (its router).

May import: core, sim, db, formats, runtime, web and the other domains (never api, viz, demo, cli).
"""
