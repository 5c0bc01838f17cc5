"""The semi-automatic pre-labeller: compact FCNs trained from scratch on a dataset's accepted labels.

``inputs`` turns views into network inputs (numpy only); ``nets``, ``training``, ``checkpoints``, ``objects`` and
``brandnames`` hold the torch parts (DESIGN.md: torch is imported only in model modules).
"""
