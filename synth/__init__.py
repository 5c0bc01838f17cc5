"""Synthetic scene generator: demo products, physics-settled tote scenes, rendering and automatic labels.

Stages, one module each: ``products`` / ``barcodes`` (what is rendered), ``poses`` and ``scene`` (sampling,
``physics`` settling), ``views`` (cameras), ``render`` (pyrender passes), ``annotate`` (labels and visible
fractions), ``augment`` (blur), ``generate`` (scenes in worker processes, yielded as records).

A pipeline: it imports ``labeling`` and never the server; ``server.services.synthetic`` and
``server.services.product_assets`` store what it makes.
"""
