"""One photo through the collection fit (``min_photos`` forced to 1) beside the unfitted one and
MediaPipe, every row on the same pixels (research/README.md, "A symmetric fit").

    OMP_NUM_THREADS=1 python research/one_photo_fit.py runs/testset/ict_tuning 20 \
        '[{"symmetry_depth": 0, "symmetry_albedo": 0}, {}]' 1

Arguments: the set, the number of identities (every photo of each is a target), a JSON list of
``CollectionFitConfig`` overrides (one row each), the number of jobs.
"""

import json
import sys

import torch

from lap_model.compare import MediaPipeRow, ModelRow, compare, targets_from_evalset
from lap_model.config import CollectionFitConfig
from lap_model.reconstruct import load_model


def main() -> None:
    root, identities, configs, jobs = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3]), int(sys.argv[4])
    torch.set_num_threads(1)
    model = load_model().model
    targets = targets_from_evalset(root, 1, identities)
    rows = [MediaPipeRow(), ModelRow(model, "1 photo, no fit", 1)]
    for overrides in configs:
        cfg = CollectionFitConfig(**overrides)
        object.__setattr__(cfg, "min_photos", 1)  # the product refuses fewer than 2: this is the point
        rows.append(ModelRow(model, "1 photo, fit " + json.dumps(overrides), 1, fit=cfg))
    for summary, row in zip(compare(targets, rows, jobs=jobs), rows, strict=True):
        name = getattr(row, "name", "MediaPipe")
        print(f"{name:60s} SIDE {summary['side_x1e2'][0]:.4f} MAD {summary['mad_deg'][0]:.3f}")
    print(len(targets), "targets")


if __name__ == "__main__":
    main()
