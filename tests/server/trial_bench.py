"""A small benchmark for the placement-trial tests: the demo catalog and hand-placed scenes (no rendering), each
object resting on the tote's floor at a pose the simulated cell settles the same way every time."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session

from labeling.vocabulary import BrandFacing, Environment, Subset
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.db.models import Product
from server.schemas.datasets import DatasetCreate
from server.schemas.scenes import SceneCreate, SceneObjectIn
from server.services.datasets import create_dataset
from server.services.product_assets import install_demo_catalog
from server.services.scenes import create_scene
from synth.poses import brand_rotation, resting_pose

Placed = tuple[str, str, float, float, float]  # product slug, brand facing, x mm, y mm, yaw degrees

# one upright box alone, then a box brand up beside one brand down
LAYOUT: Mapping[Subset, Sequence[Sequence[Placed]]] = {
    Subset.single_1: [[("demo-iris", "up", 0.0, 0.0, 20.0)]],
    Subset.clutter_3: [[("demo-juno", "up", -90.0, 10.0, -15.0), ("demo-iris", "down", 80.0, 30.0, 40.0)]],
}


def trial_bench(
    session: Session,
    blobs: BlobStore,
    name: str = "simbench",
    layout: Mapping[Subset, Sequence[Sequence[Placed]]] = LAYOUT,
) -> dict[str, list[int]]:
    """Benchmark dataset ``name`` laid out as ``layout`` (scenes ``<subset>-000`` …); committed. Returns each
    scene's instances."""
    install_demo_catalog(session, blobs)
    products = {p.slug: p for p in session.scalars(select(Product))}
    dataset = create_dataset(session, DatasetCreate(name=name, kind=DatasetKind.benchmark))
    out = {}
    for subset, scenes in layout.items():
        for k, placed in enumerate(scenes):
            objects = []
            for instance, (slug, facing, x, y, yaw) in enumerate(placed, start=1):
                p = products[slug]
                R = brand_rotation(p.shape.value, p.brand_region or {}, facing, yaw)
                T = resting_pose(p.shape.value, dict(p.size_mm), R, x, y)
                objects.append(
                    SceneObjectIn(
                        product_id=p.id, instance=instance, T_world_obj=T.tolist(), brand_facing=BrandFacing(facing)
                    )
                )
            scene = f"{subset.value}-{k:03d}"
            create_scene(
                session,
                SceneCreate(
                    dataset_id=dataset.id, name=scene, environment=Environment.virtual, subset=subset, objects=objects
                ),
            )
            out[scene] = [o.instance for o in objects]
    session.commit()
    return out
