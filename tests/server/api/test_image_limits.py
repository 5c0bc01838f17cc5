"""Uploads past ``TEXTPNP_MAX_IMAGE_PIXELS`` are refused with a 422 naming the field and the limit."""

from __future__ import annotations

from tests.conftest import Api, Catalog, intrinsics_json, png_bytes
from tests.server.conftest import SetLimits


def test_the_api_refuses_an_upload_past_the_pixel_limit(
    admin: Api, catalog: Catalog, service_limits: SetLimits
) -> None:
    service_limits(max_image_pixels=64 * 48 - 1)
    upload = {"scene_id": catalog.scene_id, "index": 5, "intrinsics": intrinsics_json()}
    answer = admin.post("/api/v1/views", data=upload, files={"colour": ("c.png", png_bytes(seed=5), "image/png")})
    assert answer.status_code == 422, answer.text
    assert "colour" in answer.text and "64 × 48" in answer.text and "TEXTPNP_MAX_IMAGE_PIXELS" in answer.text
    assert admin.get(f"/api/v1/views?scene_id={catalog.scene_id}").json()["count"] == 1
    service_limits(max_image_pixels=64 * 48)
    again = admin.post("/api/v1/views", data=upload, files={"colour": ("c.png", png_bytes(seed=5), "image/png")})
    assert again.status_code == 201, again.text
