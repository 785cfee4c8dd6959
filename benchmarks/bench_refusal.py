"""Benchmark how soon ``lap-reconstruct`` refuses what is not a photo file, beside a good photo.

    python benchmarks/bench_refusal.py

One ``python -m lap_model.cli reconstruct`` run with a FIFO, a Unix socket, a link to /dev/zero and a
symbolic link loop (``tests/model/bad_inputs``), then ``samples/astronaut.png``.  Printed: the seconds
from the start of the process to each line on stderr (each refusal, then the closing summary), the
exit status, whether the good photo's asset was written, and the whole run's seconds.  Before the
refusals were made by ``stat``, the FIFO's ``open`` blocked the run forever.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "model"))

from bad_inputs.corpus import make_special_files  # noqa: E402


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        special = make_special_files(Path(tmp) / "special")
        out = Path(tmp) / "out"
        env = dict(os.environ, PYTHONPATH=str(REPO))
        command = [sys.executable, "-m", "lap_model.cli", "reconstruct", *map(str, special.values()),
                   str(REPO / "samples" / "astronaut.png"), "--output", str(out), "--quiet"]  # fmt: skip
        start = time.perf_counter()
        run = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env)
        for line in run.stderr:
            print(f"{time.perf_counter() - start:7.3f} s  {line.rstrip()}", flush=True)
        status = run.wait(timeout=600)
        written = (out / "astronaut" / "mesh.obj").is_file()
        seconds = time.perf_counter() - start
        print(f"exit status {status}; astronaut written: {written}; {seconds:.2f} s in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
