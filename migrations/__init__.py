"""Alembic migrations of the textpnp schema (``textpnp db upgrade``)."""
