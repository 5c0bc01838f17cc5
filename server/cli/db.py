"""``textpnp db upgrade|downgrade|current|backup|restore``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Annotated, TypeVar

import typer
from tqdm import tqdm

from server.cli import common
from server.db import migrate
from server.services import backup as backups
from server.services.backup_db import Progress
from server.settings import Settings

T = TypeVar("T")

app = typer.Typer(help="Database migrations (Alembic), backups and restores.", no_args_is_help=True)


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


def _with_bar(fn: Callable[[Settings, Path, Progress], T], s: Settings, directory: Path, desc: str) -> T:
    """``fn(settings, directory, progress)`` with a byte-counting bar, closed before any error is printed."""
    bar = tqdm(total=0, unit="B", unit_scale=True, unit_divisor=1024, desc=desc)

    def progress(done: int, total: int, message: str) -> None:
        bar.total = total
        bar.set_description_str(f"{desc} {message}", refresh=False)
        bar.update(done - bar.n)

    try:
        return fn(s, directory, progress)
    finally:
        bar.close()


@app.command()
def backup(
    directory: Annotated[Path, typer.Argument(metavar="DIR", help="New (or empty) folder for the backup.")],
) -> None:
    """Back up the database and the blob store into DIR, while the server may run."""
    summary = common.run(_with_bar, backups.backup, common.settings(), directory, "backup")
    typer.echo(summary.line())


@app.command()
def restore(
    directory: Annotated[Path, typer.Argument(metavar="DIR", help="A folder `textpnp db backup` wrote.")],
) -> None:
    """Restore the backup in DIR into an empty database (TEXTPNP_DATABASE_URL) and its blob store, then migrate."""
    summary = common.run(_with_bar, backups.restore, common.settings(), directory, "restore")
    typer.echo(summary.line())
