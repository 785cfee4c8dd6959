"""Measure how fast the synthetic data reaches a trainer: ``python -m lap_model.data.speed``.

Reports photos per second, on the calling process's threads (run with OMP_NUM_THREADS=1 for the
one-core figure docs/data.md quotes), for: rendering photos of an already-made identity, making
new identities, whole on-the-fly training batches, and batches served from a built pool.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from ..config import SyntheticConfig
from .ict import make_faces
from .pool import SyntheticPool


def _rate(count: int, seconds: float) -> float:
    return count / max(seconds, 1e-9)


def measure(image_size: int = 64, supersample: int = 1, batches: int = 3, batch_identities: int = 8,
            pool_identities: int = 20, generator: str = "canonical") -> dict[str, float]:  # fmt: skip
    faces = make_faces(SyntheticConfig(image_size=image_size, supersample=supersample, generator=generator))
    faces.identity(0)
    t = time.perf_counter()
    for photo in range(20):
        faces.render_photo(0, photo, 0.5)
    photos_known_identity = _rate(20, time.perf_counter() - t)

    t = time.perf_counter()
    for index in range(1, 11):
        faces.identity(index)
    identities_per_s = _rate(10, time.perf_counter() - t)

    faces.sample_batch(1, (1, 1), 0.5, rng=-1 % 2**32)  # warm up (imports torch)
    photos, t = 0, time.perf_counter()
    for b in range(batches):
        batch = faces.sample_batch(batch_identities, (1, 6), 0.5, rng=b)
        photos += int(batch["set_mask"].sum())
    on_the_fly = _rate(photos, time.perf_counter() - t)

    with tempfile.TemporaryDirectory() as tmp:
        pool = SyntheticPool(faces, tmp, identities=pool_identities, photos_per_identity=6, levels=(0.0, 1.0))
        t = time.perf_counter()
        pool.build()
        pool_build = _rate(pool_identities * 6 * 2, time.perf_counter() - t)
        photos, t = 0, time.perf_counter()
        for b in range(50):
            batch = pool.sample_batch(batch_identities, (1, 6), 0.5, rng=b)
            photos += int(batch["set_mask"].sum())
        pooled = _rate(photos, time.perf_counter() - t)
    return {
        "render, known identity (photos/s)": photos_known_identity,
        "new identities (identities/s)": identities_per_s,
        "sample_batch on the fly (photos/s)": on_the_fly,
        "pool build (photos/s)": pool_build,
        "pool sample_batch (photos/s)": pooled,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--supersample", type=int, default=1)
    parser.add_argument("--generator", default="canonical", choices=("canonical", "ict"))
    args = parser.parse_args(argv)
    for name, value in measure(args.size, args.supersample, generator=args.generator).items():
        print(f"{name:40s} {value:8.1f}")


if __name__ == "__main__":
    main()
