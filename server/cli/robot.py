"""``textpnp robot cell|picture|pick``: the placement cell's description file, a picture of the simulated cell, and
seeded pick attempts in it (perception → grasp → checks → physics) with ground-truth or FCN perception."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np
import typer
from sqlalchemy.exc import OperationalError, ProgrammingError
from tqdm import tqdm

from server.cli import common
from server.services.errors import InvalidInput

if TYPE_CHECKING:
    from robot.cell_scene import CellObject, CellProduct
    from robot.cell_spec import CellDescription
    from robot.perception import Perceiver
    from robot.sim_camera import CellCamera
    from robot.sim_cell import SimCell

app = typer.Typer(
    help="The robot cell: a simulated dual-arm cell (UR5 + two-finger, UR3 + suction).", no_args_is_help=True
)
log = logging.getLogger(__name__)

TOOLS = ("two-finger", "suction")
VIEWS = ("overview", "fixed", "wrist", "shelf")


def cell_description(cell: Path | None) -> CellDescription:
    return _cell_file(cell)[0]


def _cell_file(cell: Path | None) -> tuple[CellDescription, str]:
    """The --cell file's description and its text as written (no --cell: the paper's cell and its bundled file)."""
    from robot.cell_file import default_cell, paper_cell_text, read_cell

    if cell is None:
        return default_cell(), paper_cell_text()
    try:
        return read_cell(cell)
    except FileNotFoundError:
        raise common.fail(f"--cell: no file {str(cell)!r}") from None
    except OSError as exc:  # a folder, no permission
        raise common.fail(f"--cell: cannot read {str(cell)!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise common.fail(f"--cell: {str(cell)!r} is not UTF-8 text") from None
    except ValueError as exc:  # read_cell's message starts with the file's name
        raise common.fail(f"--cell {exc}") from None


def _sim_cell(description: CellDescription, seed: int) -> SimCell:
    from robot.sim_cell import SimCell
    from robot.sim_layout import sim_layout

    try:
        layout = sim_layout(description)
    except ValueError as exc:
        raise common.fail(f"--cell: {exc}") from None
    return SimCell(layout, rng=np.random.default_rng(seed))


@app.command()
def cell(
    cell: Annotated[Path | None, typer.Option(help="A cell file (TOML) to check; default: the paper's cell.")] = None,
    out: Annotated[Path | None, typer.Option(help="Write the (checked) cell file here instead of printing it.")] = None,
    expand: Annotated[
        bool,
        typer.Option(
            "--expand", help="Every field written out, defaults filled in (a --cell file's comments are not kept)."
        ),
    ] = False,
) -> None:
    """Print (or write) a cell description file: the paper's cell by default, a start for a real cell's file. A
    --cell file is checked and written as it is, comments and all, unless --expand."""
    from robot.cell_file import dump_cell, save_cell_text

    description, text = _cell_file(cell)
    if expand:
        text = dump_cell(description)
    if out is None:
        typer.echo(text, nl=False)
        return
    if out.is_dir() or not out.parent.is_dir():
        raise common.fail(f"--out: expected a file in an existing folder, got {str(out)!r}")
    if expand and cell is not None and out.exists() and out.resolve() == cell.resolve():
        raise common.fail("--out: is the --cell file itself; --expand would drop its comments (write elsewhere)")
    save_cell_text(text, out)
    typer.echo(f"wrote {out}")


def _scene(dataset: str | None, scene: str | None) -> tuple[list[CellObject] | None, dict[str, CellProduct]]:
    """The stored scene's objects (None without --dataset/--scene) and the catalog."""
    from server.services.robot_cell import cell_catalog, scene_cell_objects

    if (dataset is None) != (scene is None):
        raise common.fail("--dataset and --scene: give both (a stored scene) or neither (seeded single products)")
    s = common.settings()
    try:
        with common.session(write=False, s=s) as session:
            catalog = common.run(cell_catalog, session, common.blobs(s))
            objects = None
            if dataset is not None and scene is not None:
                objects = common.run(scene_cell_objects, session, common.blobs(s), dataset, scene)
    except (OperationalError, ProgrammingError):  # SQLite's "no such table", PostgreSQL's "undefined table"
        raise common.fail(
            "the catalog has no tables yet: run `textpnp db upgrade` and `textpnp synth products demo`"
        ) from None
    return objects, catalog


@app.command()
def picture(
    out: Annotated[Path, typer.Option(help="PNG file to write.")],
    cell: Annotated[Path | None, typer.Option(help="Cell file (TOML); default: the paper's cell.")] = None,
    view: Annotated[
        str, typer.Option(help="overview | fixed (the camera over the tote) | wrist | shelf (the bins, from in front).")
    ] = "overview",
    dataset: Annotated[str | None, typer.Option(help="Load this dataset's --scene into the tote.")] = None,
    scene: Annotated[str | None, typer.Option(help="The stored scene to load (with --dataset).")] = None,
    width: Annotated[int, typer.Option(min=64, max=1280, help="Picture width, px (at most 1280).")] = 960,
    height: Annotated[int, typer.Option(min=64, max=960, help="Picture height, px (at most 960).")] = 720,
) -> None:
    """An offscreen render of the simulated cell (MuJoCo), with a stored scene in the tote when given."""
    if view not in VIEWS:
        raise common.fail(f"--view: one of {', '.join(VIEWS)}, got {view!r}")
    if out.suffix.lower() != ".png" or out.is_dir() or not out.parent.is_dir():
        raise common.fail(f"--out: expected a .png file in an existing folder, got {str(out)!r}")
    description = cell_description(cell)
    objects, _ = _scene(dataset, scene) if dataset or scene else (None, {})
    sim = _sim_cell(description, 0)
    if objects:
        from robot.cell_scene import load_scene

        load_scene(sim, objects).close()
    from robot.cell_picture import cell_picture, write_png

    write_png(cell_picture(sim, width, height, camera=view), out)
    typer.echo(f"wrote {out} ({width}×{height}, {view})")


def _single(catalog: dict[str, CellProduct], rng: np.random.Generator, brand_down: float) -> list[CellObject]:
    from robot.cell_scene import CellObject
    from synth.poses import brand_rotation, resting_pose

    products = [p for p in catalog.values() if p.brand_region]
    product = products[int(rng.integers(len(products)))]
    assert product.brand_region is not None
    facing = "down" if rng.random() < brand_down else "up"
    R = brand_rotation(product.shape, product.brand_region, facing, float(rng.uniform(-180.0, 180.0)))
    x, y = float(rng.uniform(-100.0, 100.0)), float(rng.uniform(-60.0, 60.0))
    return [CellObject(1, product, resting_pose(product.shape, dict(product.size_mm), R, x, y))]


def _perceiver_factory(
    perception: str, model: int | None, object_model: int | None, tool: str
) -> Callable[[CellCamera, dict[int, str]], Perceiver]:
    from robot.perception import GroundTruthPerceiver

    if perception == "truth":
        if model is not None or object_model is not None:
            raise common.fail("--model, --object-model: only with --perception fcn")
        return lambda camera, slugs: GroundTruthPerceiver(camera.ground_truth, slugs)
    if perception != "fcn":
        raise common.fail(f"--perception: truth or fcn, got {perception!r}")
    if model is None:
        raise common.fail(
            "--model: the brand-name model's id is needed with --perception fcn (`textpnp prelabel models`)"
        )
    if tool == "suction" and object_model is None:
        # the suction pick plans on object masks, which only the object net gives: every attempt would fail
        raise common.fail("--object-model: the object model's id is needed for --tool suction with --perception fcn")
    if tool == "two-finger" and object_model is not None:
        raise common.fail("--object-model: only for --tool suction (the two-finger pick plans from brand names)")
    from server.services.robot_perception import fcn_perceiver

    s = common.settings()
    with common.session(write=False, s=s) as session:
        try:
            fcn = fcn_perceiver(session, common.blobs(s), model, object_model)
        except InvalidInput as exc:  # name the option: which of the two ids is wrong
            option = "--object-model" if exc.field == "object_model_id" else "--model"
            raise common.fail(f"{option}: {exc.field_message}") from None
    return lambda camera, slugs: fcn


@app.command()
def pick(
    tool: Annotated[str, typer.Option(help="two-finger (the UR5, from brand names) | suction (the UR3).")],
    tries: Annotated[int, typer.Option(min=1, max=100_000, help="Attempts, each on a freshly loaded scene.")] = 10,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the scenes and the sensors.")] = 0,
    perception: Annotated[str, typer.Option(help="truth (the view's own labels) | fcn (trained models).")] = "truth",
    model: Annotated[int | None, typer.Option(help="Brand-name model id (with --perception fcn).")] = None,
    object_model: Annotated[int | None, typer.Option(help="Object model id (fcn suction picks).")] = None,
    dataset: Annotated[str | None, typer.Option(help="Pick in this dataset's --scene (its stored poses).")] = None,
    scene: Annotated[str | None, typer.Option(help="The stored scene (with --dataset).")] = None,
    target: Annotated[int | None, typer.Option(help="The instance to pick (default: what perception offers).")] = None,
    brand_down: Annotated[float, typer.Option(min=0.0, max=1.0, help="Seeded scenes: chance of brand down.")] = 0.0,
    cell: Annotated[Path | None, typer.Option(help="Cell file (TOML); default: the paper's cell.")] = None,
    depth_noise: Annotated[
        bool, typer.Option("--depth-noise/--exact-depth", help="The camera's depth with SR300 noise and holes.")
    ] = False,
) -> None:
    """Seeded pick attempts in the simulated cell; prints each failure's stage and reason and the success rate.
    Without --dataset/--scene each attempt drops one catalog product into the tote."""
    from robot.cell_scene import load_scene
    from robot.pick import suction_pick, two_finger_pick
    from synth.depth_noise import SR300Noise

    if tool not in TOOLS:
        raise common.fail(f"--tool: one of {', '.join(TOOLS)}, got {tool!r}")
    perceiver_of = _perceiver_factory(perception, model, object_model, tool)
    stored, catalog = _scene(dataset, scene)
    if stored is not None and target is not None and target not in {o.instance for o in stored}:
        raise common.fail(f"--target: scene {dataset}/{scene} has no instance {target}")
    if stored is None and target is not None:
        raise common.fail("--target: only with --dataset and --scene")
    sim = _sim_cell(cell_description(cell), seed)
    geometry = {slug: p.geometry for slug, p in catalog.items()}
    wins, stages = 0, dict[str, int]()
    bar = tqdm(range(tries), unit="pick", desc=f"{tool} ({perception})")
    for k in bar:
        objects = stored if stored is not None else _single(catalog, np.random.default_rng([seed, k]), brand_down)
        noise = SR300Noise() if depth_noise else None
        camera = load_scene(sim, objects, np.random.default_rng([seed, k, 1]), noise)
        try:
            perceiver = perceiver_of(camera, {o.instance: o.product.slug for o in objects})
            if tool == "two-finger":
                outcome = two_finger_pick(sim, camera, perceiver, geometry, target)
            else:
                outcome = suction_pick(sim, camera, perceiver, target)
        finally:
            camera.close()
        wins += outcome.success
        bar.set_postfix_str(f"{wins}/{k + 1} held", refresh=False)
        if not outcome.success:
            stages[outcome.stage] = stages.get(outcome.stage, 0) + 1
            what = ", ".join(sorted({o.product.slug for o in objects}))
            bar.write(f"try {k + 1} ({what}): failed at {outcome.stage}: {outcome.reason}")
    bar.close()
    failed = ", ".join(f"{n} at {stage}" for stage, n in sorted(stages.items())) or "none"
    typer.echo(f"{tool} picks held: {wins}/{tries} ({wins / tries:.0%}); failed: {failed}")
