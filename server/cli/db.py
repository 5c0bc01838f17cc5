"""``textpnp db upgrade|downgrade|current``."""

from __future__ import annotations

from typing import Annotated

import typer

from server.cli import common
from server.db import migrate

app = typer.Typer(help="Database migrations (Alembic).", no_args_is_help=True)


@app.command()
def upgrade(revision: Annotated[str, typer.Argument(help="Target revision.")] = "head") -> None:
    """Migrate up (default: to the newest revision)."""
    url = common.settings().resolved_database_url
    migrate.upgrade(url, revision)
    typer.echo(f"database at {migrate.current(url) or 'base (empty)'}")


@app.command()
def downgrade(
    revision: Annotated[str, typer.Argument(help="Target revision; 'base' empties the database.")] = "-1",
) -> None:
    """Migrate down (default: one revision)."""
    url = common.settings().resolved_database_url
    migrate.downgrade(url, revision)
    typer.echo(f"database at {migrate.current(url) or 'base (empty)'}")


@app.command()
def current() -> None:
    """Print the revision the database is at."""
    url = common.settings().resolved_database_url
    rev = migrate.current(url)
    typer.echo(f"{rev or 'base (empty)'} (head is {migrate.head()})")
