"""Multi-view RGB-D capture with a UR5 (not built yet)."""
