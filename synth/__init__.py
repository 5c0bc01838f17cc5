"""Synthetic scene generator: demo products, physics-settled tote scenes, rendering and automatic labels.

Stages, one module each: ``products`` / ``barcodes`` (what is rendered), ``catalog`` (into the database),
``poses`` and ``scene`` (sampling, ``physics`` settling), ``views`` (cameras), ``render`` (pyrender passes),
``annotate`` (labels and visible fractions), ``augment`` (blur), ``generate`` (workers and writing).
"""
