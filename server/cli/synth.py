"""``textpnp synth products list|demo|add``."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer
from pydantic import ValidationError

from labeling.vocabulary import ProductShape
from server.cli import common
from server.schemas.products import ProductCreate
from server.services.product_assets import add_product_from_photos, install_demo_catalog
from server.services.products import list_products

app = typer.Typer(
    help="Synthetic data: products (scene generation lands with the synthetic generator).", no_args_is_help=True
)
products_app = typer.Typer(help="Products with face textures.", no_args_is_help=True)
app.add_typer(products_app, name="products")


def _size(shape: ProductShape, text: str) -> dict[str, float]:
    keys = ("width", "depth", "height") if shape is ProductShape.box else ("radius", "height")
    try:
        values = [float(v) for v in text.lower().split("x")]
    except ValueError:
        raise common.fail(f"size: expected numbers like {'x'.join('1' * len(keys))} (mm), got {text!r}") from None
    if len(values) != len(keys):
        raise common.fail(f"size: a {shape.value} is {' × '.join(keys)} in mm, e.g. {'x'.join(['100'] * len(keys))}")
    return dict(zip(keys, values, strict=True))


def _region(text: str | None, option: str) -> dict[str, object] | None:
    if text is None:
        return None
    face, _, rect = text.partition(":")
    try:
        u0, v0, u1, v1 = (float(v) for v in rect.split(","))
    except ValueError:
        raise common.fail(f"{option}: expected FACE:u0,v0,u1,v1 in [0, 1], got {text!r}") from None
    return {"face": face, "u0": u0, "v0": v0, "u1": u1, "v1": v1}


@products_app.command("list")
def list_() -> None:
    """List the catalog's products."""
    with common.session(write=False) as session:
        rows, count = list_products(session, 0, 1000)
        for p in rows:
            size = " × ".join(f"{v:g}" for v in p.size_mm.values())
            faces = ", ".join(sorted(p.textures)) or "—"
            typer.echo(f"{p.id:>4}  {p.slug:<20} {p.shape.value:<9} {size:<18} mm  {p.brand_text!r}  faces: {faces}")
    typer.echo(f"{count} product(s)")


@products_app.command("demo")
def demo() -> None:
    """Add the 20 built-in demo products (drawn faces, one brand name each, EAN-13 barcodes)."""
    with common.session(write=True) as session:
        products = common.run(install_demo_catalog, session, common.blobs(common.settings()))
    typer.echo(f"{len(products)} demo product(s) in the catalog")


@products_app.command("add")
def add(
    slug: Annotated[str, typer.Argument(help="Product id: lower-case letters, digits, - and _.")],
    brand: Annotated[str, typer.Option(help="Brand name as printed.")],
    shape: Annotated[ProductShape, typer.Option(help="box or cylinder.")],
    size: Annotated[str, typer.Option(help="mm: WIDTHxDEPTHxHEIGHT for a box, RADIUSxHEIGHT for a cylinder.")],
    face: Annotated[
        list[str],
        typer.Option(
            help="FACE=PHOTO, repeatable (box: front back left right top bottom; cylinder: wrap [top bottom])."
        ),
    ],
    brand_region: Annotated[str | None, typer.Option(help="FACE:u0,v0,u1,v1 of the brand name.")] = None,
    barcode_region: Annotated[str | None, typer.Option(help="FACE:u0,v0,u1,v1 of the barcode.")] = None,
    barcode: Annotated[str | None, typer.Option(help="EAN digits.")] = None,
) -> None:
    """Add a product from face photos and the brand / barcode rectangles."""
    photos = {}
    for item in face:
        name, sep, path = item.partition("=")
        if not sep:
            raise common.fail(f"face: expected FACE=PHOTO, got {item!r}")
        photos[name] = Path(path)
    try:
        data = ProductCreate.model_validate(
            {
                "slug": slug,
                "brand_text": brand,
                "shape": shape,
                "size_mm": _size(shape, size),
                "brand_region": _region(brand_region, "brand-region"),
                "barcode_region": _region(barcode_region, "barcode-region"),
                "barcode": barcode,
            }
        )
    except ValidationError as exc:
        raise common.invalid(exc) from None
    with common.session(write=True) as session:
        product = common.run(add_product_from_photos, session, common.blobs(common.settings()), data, photos)
        typer.echo(f"added {product.slug} (id {product.id}) with faces {', '.join(sorted(product.textures))}")


@app.command()
def generate(
    dataset: Annotated[str, typer.Option(help="Dataset name (kind virtual train); created when missing.")],
    scenes: Annotated[int, typer.Option(help="Scenes in the dataset; a re-run adds the missing ones.")] = 1,
    views: Annotated[int, typer.Option(help="Views per scene on the view sphere.")] = 54,
    objects: Annotated[int, typer.Option(help="Objects dropped into the tote per scene.")] = 3,
    duplicates: Annotated[bool, typer.Option(help="Allow a product more than once in a scene.")] = False,
    brand_down: Annotated[float, typer.Option(help="Probability that an object lands brand down.")] = 0.0,
    augment: Annotated[bool, typer.Option(help="Add 2 motion-blur and 2 defocus views per base view.")] = True,
    seed: Annotated[int, typer.Option(help="Seed of the run (stored on every scene).")] = 0,
    workers: Annotated[int, typer.Option(help="Rendering processes.")] = 1,
    scheduler: Annotated[
        str | None, typer.Option(help="Run the rendering on a Dask cluster, e.g. tcp://host:8786.")
    ] = None,
) -> None:
    """Render annotated synthetic scenes into a dataset, resuming where a previous run stopped."""
    from tqdm import tqdm

    from server.services.synthetic import generate as run_generate
    from synth.generate import GenerateRequest

    common.checked_name(dataset, "--dataset")
    request = GenerateRequest(dataset, scenes, views, objects, duplicates, brand_down, augment, seed, workers)
    s = common.settings()
    common.upgrade(s)
    db = common.database(s)
    bar = tqdm(total=scenes, unit="scene", desc="synth")
    start = time.perf_counter()

    def progress(done: int, total: int, written_views: int) -> None:
        bar.update(done - bar.n)
        elapsed = time.perf_counter() - start
        bar.set_postfix_str(f"{written_views / elapsed:.1f} views/s" if elapsed > 0 else "")

    client = common.dask_client(scheduler)
    try:
        with db.write_session() as session:
            executor = client.get_executor() if client is not None else None
            report = common.run(
                run_generate, session, common.blobs(s), request, common.admin_user(session), progress, executor
            )
    finally:
        bar.close()
        db.dispose()
        if client is not None:
            client.close()
    count = report.labels_dropped
    dropped = f"; {count} label(s) refused by the label checks (see the log)" if count else ""
    typer.echo(
        f"dataset {dataset}: {report.scenes_written} scene(s) written ({report.views_written} views), "
        f"{report.scenes_skipped} already there, {report.seconds:.1f} s{dropped}"
    )
