"""Shared test helpers. Under CI (``CI`` set, as ``.ci/run`` does) a test whose service is
missing fails instead of skipping: .ci/run provides PostgreSQL, Chromium and two threads, so a
skip there would hide a broken set-up (issue 25)."""
import os

import pytest


def under_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def require_service(reason: str) -> None:
    """Fail under CI, skip elsewhere: call where a test finds its service missing."""
    if under_ci():
        pytest.fail(f"{reason} (CI is set: .ci/run provides this service, so a skip is a failure)",
                    pytrace=False)
    pytest.skip(reason)


def chromium(what: str) -> str:
    """Path of a Chromium binary; fails under CI, skips elsewhere, when there is none."""
    import shutil
    for c in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(c)
        if p:
            return p
    require_service(f"{what}: chromium is not installed (apt-get install -y chromium; .ci/run does)")
