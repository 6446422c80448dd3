"""Machinery every domain uses and none owns: the event bus (persisted, replayable events and
their signals), PostgreSQL LISTEN/NOTIFY, the audit trail, background jobs (local runner and the
procrastinate queue), the live trials' recording writer, the live-plot feed and the virtual
Lokomat as a device.

May import: core, sim, db and formats. Nothing here knows a domain: job kinds are named by
``"module:function"`` strings, resolved in the process that runs the job.
"""
