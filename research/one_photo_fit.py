"""One photo through the collection fit (``min_photos`` forced to 1), and the one-photo depth blended
with its mirror image (d_t -> (1 - a) d_t + a (d_t + flip d_t) / 2, re-rendered in the target's view),
beside the unfitted photo and MediaPipe, every row on the same pixels (research/README.md, "A
symmetric fit").

    OMP_NUM_THREADS=1 python research/one_photo_fit.py runs/testset/ict_tuning 20 \
        '[{"symmetry_depth": 0, "symmetry_albedo": 0}, {}]' 1

Arguments: the set, the number of identities (every photo of each is a target), a JSON list of
``CollectionFitConfig`` overrides (one row each), the number of jobs.
"""

import dataclasses
import json
import sys

import torch

from lap_model.compare import MediaPipeRow, ModelRow, compare, target_face_depth, targets_from_evalset
from lap_model.config import CollectionFitConfig
from lap_model.reconstruct import load_model


class MirroredRow(ModelRow):
    """One photo, its depth d_t blended with its mirror image by ``amount``."""

    def __init__(self, model, amount: float):
        super().__init__(model, f"1 photo, mirror blend {amount}", 1)
        self.amount = amount

    @torch.no_grad()
    def predict(self, target):
        from lap_model.metrics import network_input
        from lap_model.prior import inputs_for

        photos = network_input(target.images[0])[None, None]
        prior = inputs_for(target.landmarks[:1], target.images[0].shape[0], self.model.cfg.renderer)
        out = self.model(photos, target_index=0, resolution=64, render_set=False, prior=prior)
        d = out.target_depth[:1]
        d = (1 - self.amount) * d + self.amount * (d + d.flip(-1)) / 2
        light, view = out.target_light[:1], out.target_view[:1]
        r = self.model.renderer.render(out.target_albedo[:1], d, light, view, 64)
        out = dataclasses.replace(out, target_depth=d, target_view_depth=r.view_depth, target_mask=r.mask)
        return target_face_depth(out, self.model.cfg, target.gt_depth.shape[0])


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
    rows += [MirroredRow(model, amount) for amount in (0.25, 0.5, 1.0)]
    for summary, row in zip(compare(targets, rows, jobs=jobs), rows, strict=True):
        name = getattr(row, "name", "MediaPipe")
        print(f"{name:60s} SIDE {summary['side_x1e2'][0]:.4f} MAD {summary['mad_deg'][0]:.3f}")
    print(len(targets), "targets")


if __name__ == "__main__":
    main()
