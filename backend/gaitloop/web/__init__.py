"""HTTP plumbing the domains' endpoints share: the database session per request, the route
class, the one error shape and its handlers, lookups, common schemas and Server-Sent Events.

May import: core, db, formats and runtime (never a domain, api, viz or cli).
"""
