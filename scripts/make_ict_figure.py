"""The ICT test set at a glance: Cycles' photos above the project renderer's and the ground truth.

    python scripts/make_ict_testset.py runs/testset; python scripts/make_ict_testset.py runs/testset --raster
    python scripts/make_ict_figure.py runs/testset --out docs/img/ict_testset.png

Per identity (the first two held-out ones): the six path-traced photos, the same photos by the
project's renderer, and their ground-truth depth (nearer = brighter, each map stretched to its own range).
"""

import argparse
from pathlib import Path

import numpy as np
from PIL import Image

from lap_model.data.evalset import read_evalset
from lap_model.data.sheet import depth_to_image


def rows_of(root: Path, identities: int) -> list[np.ndarray]:
    traced = list(read_evalset(root / "ict_pathtraced"))
    raster = {(p.identity, p.name): p for p in read_evalset(root / "ict_raster")}
    names = sorted({p.identity for p in traced})[:identities]
    rows = []
    for ident in names:
        photos = [p for p in traced if p.identity == ident]
        rows.append(np.concatenate([p.image for p in photos], axis=1))
        rows.append(np.concatenate([raster[(ident, p.name)].image for p in photos], axis=1))
        rows.append(np.concatenate([depth_to_image(p.depth) for p in photos], axis=1))
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", type=Path)
    p.add_argument("--identities", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("docs/img/ict_testset.png"))
    args = p.parse_args(argv)
    sheet = np.concatenate(rows_of(args.root, args.identities), axis=0)
    image = Image.fromarray((np.clip(sheet, 0, 1) * 255).astype(np.uint8))
    image.resize((image.width * 2, image.height * 2), Image.NEAREST).save(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
