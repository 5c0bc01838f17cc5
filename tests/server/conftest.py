from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from server.settings import get_settings

SetLimits = Callable[..., None]


@pytest.fixture
def service_limits(monkeypatch: pytest.MonkeyPatch) -> Iterator[SetLimits]:
    """Set process-wide ``Settings`` values (``max_image_pixels=1000``) as their ``TEXTPNP_`` variables would,
    for this test only: the checks deep in the services read ``get_settings()``."""

    def set_limits(**values: object) -> None:
        for name, value in values.items():
            monkeypatch.setenv(f"TEXTPNP_{name.upper()}", str(value))
        get_settings.cache_clear()

    get_settings.cache_clear()
    yield set_limits
    monkeypatch.undo()
    get_settings.cache_clear()
