"""Write a contact sheet of synthetic identities (docs/img/contact_sheet.png by default).

python scripts/make_contact_sheet.py [--out PATH] [--size 64] [--identities 0 101 ...] [--difficulty 0.5]
python scripts/make_contact_sheet.py --generator ict --out docs/img/contact_sheet_ict.png  # ICT generator
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lap_model.config import SyntheticConfig
from lap_model.data import contact_sheet
from lap_model.data.ict import make_faces


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs/img/contact_sheet.png"
    )
    parser.add_argument("--size", type=int, default=64, choices=(64, 128))
    parser.add_argument("--identities", type=int, nargs="+", default=[0, 101, 103, 109, 122])
    parser.add_argument("--photos", type=int, default=6)
    parser.add_argument("--difficulty", type=float, default=0.5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--generator", default="canonical", choices=("canonical", "ict"))
    args = parser.parse_args(argv)
    cfg = SyntheticConfig(image_size=args.size, generator=args.generator)
    faces = make_faces(cfg, seed=args.seed)
    sheet = contact_sheet(faces, args.identities, args.photos, args.difficulty, path=args.out,
                          zoom=2 if args.size == 64 else 1)  # fmt: skip
    print(f"wrote {args.out} ({sheet.shape[1]}x{sheet.shape[0]})")


if __name__ == "__main__":
    main()
