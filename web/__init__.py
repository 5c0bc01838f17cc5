"""Jinja2 templates and static files of the browser UI."""
