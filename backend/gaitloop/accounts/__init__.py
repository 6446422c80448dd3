"""Accounts: who may do what. Users and roles, passwords (argon2id), sign-in sessions, login rate
limiting, device service tokens, and the request principal every router depends on.

Modules: ``users`` (hashing, creation, listing), ``user_admin`` (role, active flag, name,
password reset), ``sign_in`` (sessions, rate limit, device tokens), ``dependencies`` (the
principal and role dependencies), ``*_schemas`` and ``*_endpoints`` (``/auth``, ``/users``,
``/service-tokens``).

May import: core, sim, db, formats, runtime, web and the other domains (never api, viz, demo, cli).
"""
