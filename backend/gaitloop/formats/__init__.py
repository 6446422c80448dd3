"""File and storage formats, both ways: recording files (CSV/JSON uploads), the stored recording
blob, features as JSON, the tidy-table study format, the export's table schemas, CSV tables and
signal files, and a simulated study in tidy form.

May import: core, sim and db (for row types only); no service, no web.
"""
