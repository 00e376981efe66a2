"""The dashboard: static HTML, CSS and JavaScript shipped in the package, served as they are.

No build step and nothing fetched from elsewhere: the page talks to the same API as any
client (with the key the user types, kept in the browser's session storage).
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import HTMLResponse, RedirectResponse, Response

__all__ = ["router"]

router = APIRouter(include_in_schema=False)

FOLDER = Path(__file__).resolve().parent.parent / "ui"
#: The files the page is made of, and their media types: nothing else is served.
ASSETS = {"app.js": "text/javascript", "plots.js": "text/javascript", "style.css": "text/css"}
_CACHE = {"Cache-Control": "no-cache"}


@router.get("/")
def root() -> RedirectResponse:
    return RedirectResponse("/ui", status_code=307)


@router.get("/ui")
def page() -> HTMLResponse:
    return HTMLResponse((FOLDER / "index.html").read_text(encoding="utf-8"), headers=_CACHE)


@router.get("/ui/{name}")
def asset(name: str) -> Response:
    if name not in ASSETS:
        raise HTTPException(404, f"no dashboard file {name!r}")
    return Response((FOLDER / name).read_bytes(), media_type=ASSETS[name], headers=_CACHE)
