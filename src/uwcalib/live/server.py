"""The live page over a :class:`~uwcalib.live.session.LiveSession`: a Starlette app
(:func:`make_app`) served by uvicorn (:func:`serve`).

Endpoints: ``/`` the page (static HTML and a small script, no build step: it polls the two
below); ``/state.json`` :meth:`LiveSession.state`; ``/frame.jpg`` the latest frame, corners and
the suggested next board outline drawn; ``/thumb/{index}.jpg`` a kept frame; ``POST /calibrate``
:meth:`LiveSession.calibrate_now` into the next ``calibration-NNN`` folder of ``out_folder``
(a JSON body ``{"force": true}`` writes an untrusted calibration too; ``{"report": false}``
skips the HTML report).
"""

from __future__ import annotations

import threading
from importlib import resources
from pathlib import Path

from ..core.errors import InputError
from .writing import next_folder

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8750
NO_CACHE = {"Cache-Control": "no-store"}


def require_server() -> None:
    """Starlette and uvicorn importable, else InputError saying how to install them."""
    import importlib.util

    missing = [name for name in ("starlette", "uvicorn") if importlib.util.find_spec(name) is None]
    if missing:
        raise InputError(f"uwcalib live needs {' and '.join(missing)}: pip install 'uwcalib[live]'")


def page_html() -> str:
    return resources.files(__package__).joinpath("page.html").read_text(encoding="utf-8")


def make_app(session, out_folder=".", report: bool = True):
    """The Starlette app of ``session``; "calibrate now" writes under ``out_folder`` (with the
    HTML report unless ``report`` is False or the request says so)."""
    from starlette.applications import Starlette
    from starlette.responses import HTMLResponse, JSONResponse, Response
    from starlette.routing import Route

    out_folder = Path(out_folder)
    one_at_a_time = threading.Lock()  # two clicks: the second waits, then takes the next folder

    html = page_html()  # read once: it is the package's own file

    def page(request):
        return HTMLResponse(html, headers=NO_CACHE)

    def state(request):  # sync endpoints run in Starlette's thread pool
        return JSONResponse(session.state(), headers=NO_CACHE)

    def frame(request):
        return Response(session.picture(), media_type="image/jpeg", headers=NO_CACHE)

    def thumb(request):
        data = session.thumb(request.path_params["index"])
        return Response(status_code=404) if data is None else Response(data, media_type="image/jpeg")

    async def calibrate(request):
        from starlette.concurrency import run_in_threadpool

        try:
            asked = await request.json() if await request.body() else {}
        except ValueError:
            asked = None
        if not isinstance(asked, dict):
            return JSONResponse({"error": "the body: a JSON object such as {\"force\": true}"}, status_code=400)
        return await run_in_threadpool(_calibrate, bool(asked.get("force", False)),
                                       report and bool(asked.get("report", True)))

    def _calibrate(force: bool, with_report: bool):
        with one_at_a_time:
            try:
                return JSONResponse(session.calibrate_now(next_folder(out_folder), force=force, report=with_report))
            except InputError as exc:
                return JSONResponse({"error": str(exc)}, status_code=400)

    return Starlette(routes=[
        Route("/", page), Route("/state.json", state), Route("/frame.jpg", frame),
        Route("/thumb/{index:int}.jpg", thumb), Route("/calibrate", calibrate, methods=["POST"]),
    ])


def check_address(host: str, port: int) -> None:
    """The address can be bound (before the session starts): else InputError naming it."""
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise InputError(f"host {host}: not an address of this machine ({exc.strerror})", param="host") from None
    family, _, _, _, address = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as exc:
            raise InputError(f"port {port}: cannot listen on {host}:{port} ({exc.strerror})", param="port") from None


def serve(app, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> None:
    """Serve ``app`` until interrupted (uvicorn, its own log at warnings only)."""
    import uvicorn

    uvicorn.run(app, host=host, port=port, log_level="warning")
