"""What researchers take out: the study tables (Table VII, ✓/✗/? agreement, inter-rater
agreement), the printable report, and the study export (data package zip or JSON) with its job,
its stored files and its row builders.

May import: core, sim, db, formats, runtime, web and the other domains (never api, viz, demo, cli).
"""
