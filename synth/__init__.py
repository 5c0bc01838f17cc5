"""Synthetic scene generator (issue: synthetic generator). Not built yet: ``textpnp demo`` draws its own views."""
