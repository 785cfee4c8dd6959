"""The batch's report files: ``report.json`` (the run, every person, every skipped file with why) and
``report.csv`` (one row a person), each written whole and then moved into place."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path


def summary_of(args, rows: list[dict], skipped: list[tuple[Path, str]], seconds: float) -> dict:
    """report.json's content: the call, the counts, each person's row and the files passed over."""
    return {
        "input": str(Path(args.photos)),
        "output": str(Path(args.output)),
        "people": len(rows),
        "succeeded": sum(r["status"] == "ok" for r in rows),
        "partial": sum(r["status"] == "partial" for r in rows),
        "failed": sum(r["status"] == "failed" for r in rows),
        "seconds": seconds,
        "settings": {k: v for k, v in vars(args).items() if k not in ("photos", "output")},
        "results": rows,
        "skipped": [{"file": str(path), "reason": reason} for path, reason in skipped],
    }


def _csv_row(r: dict, stages: tuple[str, ...]) -> list:
    t = r["timings"]
    return [
        r["person"],
        r["status"],
        len(r["photos"]),
        len(r["used_photos"]),
        " | ".join(r["errors"]),
        " | ".join(r["warnings"]),
        *[t.get(s, "") for s in stages],
        round(sum(t.values()), 4),
        r.get("check", {}).get("ssim_photo", ""),
        r.get("check", {}).get("psnr_photo", ""),
    ]


def write_reports(out: Path, summary: dict, rows: list[dict], stages: tuple[str, ...]) -> None:
    """``out/report.json`` and ``out/report.csv`` (the seconds of each of ``stages`` a column)."""
    tmp = out / ".report.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2))
    os.replace(tmp, out / "report.json")
    tmp = out / ".report.csv.tmp"
    header = ["person", "status", "photos", "used_photos", "errors", "warnings"]
    header += [f"{s} (s)" for s in stages] + ["total (s)", "check SSIM vs photo", "check PSNR vs photo (dB)"]
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow(_csv_row(r, stages))
    os.replace(tmp, out / "report.csv")
