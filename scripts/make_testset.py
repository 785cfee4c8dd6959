"""Write the held-out synthetic test set the README's numbers are measured on.

    python scripts/make_testset.py runs/testset   # 30 identities x 6 photos in runs/testset/synthetic_heldout
    python scripts/make_testset.py runs/testset --first 1000 --name synthetic_confirm   # a second, unseen set

Identities come from the held-out index range, which training never draws (docs/data.md).
"""

import argparse

from lap_model.data.evalset import write_synthetic_evalset
from lap_model.data.synthetic import SyntheticFaces

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("root")
p.add_argument("--identities", type=int, default=30)
p.add_argument("--difficulty", type=float, default=0.6)
p.add_argument("--first", type=int, default=0, help="the first held-out identity (another set)")
p.add_argument("--name", default="synthetic_heldout", help="the set's folder name")
args = p.parse_args()
print(
    write_synthetic_evalset(
        args.root,
        args.name,
        SyntheticFaces(seed=0),
        identities=args.identities,
        photos_per_identity=6,
        difficulty=args.difficulty,
        first=args.first,
    )
)
