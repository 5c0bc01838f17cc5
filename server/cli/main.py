"""The ``textpnp`` command: subcommands parse their arguments and call library functions."""

from __future__ import annotations

import logging
from typing import Annotated

import typer

from server.cli import common
from server.cli.benchmark import app as benchmark_app
from server.cli.capture import app as capture_app
from server.cli.datasets import eval_app, export, import_app
from server.cli.db import app as db_app
from server.cli.prelabel import app as prelabel_app
from server.cli.robot import app as robot_app
from server.cli.synth import app as synth_app
from server.cli.trials import app as trials_app
from server.cli.users import app as users_app
from server.cli.views import app as views_app
from server.cli.worker import worker

app = typer.Typer(
    help="textpnp: datasets and labels for robot pick-and-place with semantic labels.", no_args_is_help=True
)
app.add_typer(db_app, name="db")
app.add_typer(users_app, name="users")
app.add_typer(views_app, name="views")
app.add_typer(synth_app, name="synth")
app.command("export")(export)
app.add_typer(import_app, name="import")
app.add_typer(eval_app, name="eval")
app.add_typer(prelabel_app, name="prelabel")
app.add_typer(benchmark_app, name="benchmark")
app.add_typer(capture_app, name="capture")
app.add_typer(robot_app, name="robot")
app.add_typer(trials_app, name="trials")
app.command()(worker)


@app.callback()
def main(verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Debug logging.")] = False) -> None:
    logging.getLogger("alembic").setLevel(logging.WARNING)
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )


@app.command()
def serve(
    host: Annotated[str | None, typer.Option(help="Interface to listen on.")] = None,
    port: Annotated[int | None, typer.Option(help="TCP port.")] = None,
    workers: Annotated[
        int,
        typer.Option(
            min=1,
            max=64,
            help="API processes sharing the port (PostgreSQL: every request's state is in the database; on "
            "SQLite more than one only adds processes queueing for its one writer).",
        ),
    ] = 1,
) -> None:
    """Migrate the database, then serve the API and the web UI.

    On SQLite the server also runs queued jobs itself; on PostgreSQL start `textpnp worker` processes for them
    (TEXTPNP_JOBS_IN_PROCESS=true makes the server run them too)."""
    settings = common.settings()
    common.run(common.upgrade, settings)
    common.serve(settings, host or settings.host, port or settings.port, workers)


@app.command()
def demo(
    host: Annotated[str, typer.Option(help="Interface to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port.")] = 8000,
    no_serve: Annotated[bool, typer.Option("--no-serve", help="Build the demo dataset and stop.")] = False,
) -> None:
    """Migrate a database, create a local admin, render a small synthetic dataset, print the credentials, serve."""
    from server.demo import build_demo, ensure_admin

    settings = common.settings()
    common.run(common.upgrade, settings)
    db = common.database(settings)
    with db.write_session() as session:
        password, token = common.run(ensure_admin, session)
        report = common.run(build_demo, session, common.blobs(settings))
    db.dispose()
    typer.echo(
        f"demo dataset: {report.scenes_written} synthetic scene(s) rendered ({report.views_written} views), "
        f"{report.scenes_skipped} already there"
    )
    typer.echo(f"URL:       http://{host}:{port}/")
    typer.echo("user:      admin")
    typer.echo(f"password:  {password}")
    typer.echo(f"API token: {token}")
    if not no_serve:
        common.serve(settings, host, port)
