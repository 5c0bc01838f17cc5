from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse

from labeling.formats.model import categories_for
from server.api.deps import CurrentUser, Reader, SessionDep, SessionRoute, SettingsDep
from server.api.routes.jobs import enqueue
from server.job_kinds import export_request
from server.schemas.exports import CategoryOut, ExportIn
from server.schemas.jobs import JobOut
from server.services import exports as svc
from server.services import jobs
from server.services.errors import Conflict

router = APIRouter(prefix="/exports", tags=["exports"], route_class=SessionRoute)


@router.get("/categories", response_model=list[CategoryOut])
def categories(session: SessionDep, _: Reader) -> list[CategoryOut]:
    """The export's category ids for the current catalog (COCO ids, fixed per kind and product id: see
    ``CATEGORY_KIND_STRIDE``). An export lists the ones it holds, in this order: a YOLO class is a category's 0-based
    position among those (``exported_categories`` in the export's ``export.json``)."""
    return [
        CategoryOut(id=c.id, name=c.name, kind=c.kind, product=c.product)
        for c in categories_for(svc.catalog_entries(session))
    ]


@router.post("", response_model=JobOut, status_code=202)
def create_export(data: ExportIn, request: Request, session: SessionDep, user: CurrentUser) -> JobOut:
    """Queue an export job; follow it at ``/jobs/{id}`` and download the zip at ``/exports/{id}/download``."""
    svc.check_request(session, export_request(data))  # a bad request is a 422 now, not a failed job later
    return enqueue(request, session, "export", data.model_dump(mode="json"), user)


@router.get("/{job_id}/download", response_class=FileResponse, responses={200: {"content": {"application/zip": {}}}})
def download(job_id: int, session: SessionDep, settings: SettingsDep, _: Reader) -> FileResponse:
    job = jobs.get_job(session, job_id)
    if job.kind != "export" or job.status.value != "succeeded" or not job.result:
        raise Conflict(f"job {job_id} is not a finished export ({job.status.value})")
    path = settings.data_dir / "exports" / str(job.result["file"])
    return FileResponse(path, media_type="application/zip", filename=f"textpnp-{job.params['format']}-{job_id}.zip")
