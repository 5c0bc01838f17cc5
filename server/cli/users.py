"""``textpnp users create``."""

from __future__ import annotations

from typing import Annotated

import typer
from pydantic import ValidationError

from server.cli import common
from server.db.enums import Role
from server.schemas.users import UserCreate
from server.services.users import create_user

app = typer.Typer(help="Users and their API tokens.", no_args_is_help=True)


@app.command()
def create(
    name: Annotated[str, typer.Argument(help="User name (letters, digits, . _ -).")],
    role: Annotated[Role, typer.Option(help="annotator, reviewer or admin.")],
    password: Annotated[str | None, typer.Option(help="Browser login password; generated when not given.")] = None,
) -> None:
    """Create a user; prints the API token (shown only now) and the browser password."""
    try:
        data = UserCreate(name=name, role=role, password=password)
    except ValidationError as exc:
        raise common.invalid(exc) from None
    with common.session(write=True) as session:
        created = common.run(create_user, session, data)
    typer.echo(f"user:      {created.user.name} ({created.user.role.value})")
    typer.echo(f"password:  {created.password}")
    typer.echo(f"API token: {created.token}  (shown once; store it now)")
