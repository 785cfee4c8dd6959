"""Follow one reconstruction through the code: how often it crosses between the packages' modules.

    python research/trace_crossings.py                 # this checkout (the package as installed)
    PYTHONPATH=/path/to/other/checkout python research/trace_crossings.py   # another version

``sys.setprofile`` records every call from a first-party module (``lap_model``, ``lap_blender_addon``)
into a function of another first-party module while ``lap_blender_addon.api.compute`` turns the
sample photo into mesh arrays (the model loaded and warmed up first, so loading is not counted).
Prints the crossings (calls into another module), the distinct modules visited ("rooms"), and the
returns to a module the trace had already left.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIRST_PARTY = ("lap_model", "lap_blender_addon")


def _module(frame) -> str | None:
    name = frame.f_globals.get("__name__", "")
    return name if name.split(".")[0] in FIRST_PARTY else None


def trace(fn) -> dict:
    crossings, visits = [], []

    def profile(frame, event, arg):
        if event != "call":
            return
        callee, caller = _module(frame), frame.f_back and _module(frame.f_back)
        if callee and caller and callee != caller:
            crossings.append((caller, callee))
            if not visits or visits[-1] != callee:
                visits.append(callee)

    sys.setprofile(profile)
    try:
        fn()
    finally:
        sys.setprofile(None)
    returns = sum(1 for i, m in enumerate(visits) if m in visits[:i])
    return {"crossings": len(crossings), "rooms": len(set(visits)), "returns to a room left": returns}


def _request(photo: str):
    from lap_blender_addon import api

    if hasattr(api, "request_of"):
        return api.request_of([photo], collection_fit=False)
    return api.Request(photos=(photo,), collection_fit=False)


def main() -> int:
    from lap_blender_addon import api

    photo = str(ROOT / "samples" / "astronaut.png")
    request = _request(photo)
    api.compute(request)  # warm up: the model, MediaPipe and the caches load outside the trace
    result = trace(lambda: api.compute(request))
    for key, value in result.items():
        print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
