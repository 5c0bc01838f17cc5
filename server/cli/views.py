"""``textpnp views import``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from tqdm import tqdm

from labeling.vocabulary import Environment
from server.cli import common
from server.db.enums import DatasetKind
from server.importer import ImportFailed, import_views

app = typer.Typer(help="Views (camera images) of scenes.", no_args_is_help=True)


@app.command("import")
def import_(
    folder: Annotated[Path, typer.Argument(help="Folder of colour images (or of scene sub-folders).")],
    dataset: Annotated[str, typer.Option(help="Dataset name; created when missing.")],
    kind: Annotated[DatasetKind, typer.Option(help="Kind of a newly created dataset.")] = DatasetKind.other,
    environment: Annotated[Environment, typer.Option(help="real or virtual.")] = Environment.real,
) -> None:
    """Import colour images with optional ``*_depth.png`` beside them; all or nothing, re-runs skip what is there."""
    common.checked_name(dataset, "--dataset")
    s = common.settings()
    common.upgrade(s)
    db = common.database(s)
    bar = tqdm(total=0, unit="view", desc="import")

    def progress(done: int, total: int, name: str) -> None:
        bar.total = total
        bar.n = done
        bar.set_postfix_str(name, refresh=True)

    try:
        with db.write_session() as session:
            report = import_views(
                session,
                common.blobs(s),
                folder,
                dataset,
                kind=kind,
                environment=environment,
                progress=progress,
            )
    except ImportFailed as exc:
        bar.close()
        raise common.fail(f"{exc.message} (nothing imported)") from None
    finally:
        db.dispose()
    bar.close()
    typer.echo(
        f"dataset {dataset}: {report.scenes} scene(s), {report.views_created} view(s) imported, "
        f"{report.views_skipped} already there"
    )
