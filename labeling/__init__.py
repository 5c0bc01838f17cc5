"""Pure labelling domain: polygon geometry, the papers' label criteria, formats and metrics.

Imports nothing of the project and none of FastAPI, SQLAlchemy or pyrender.
"""
