"""Six-photo depth of the collection fit under other step schedules, scored side by side on the same
pixels (research: the shipped fit keeps its schedule; research/README.md, "Faster collection fits").

    python scripts/make_testset.py runs/testset
    OMP_NUM_THREADS=1 python research/fit_schedules.py 30 \
        '[{}, {"coarse_size": 32, "coarse_steps": 120, "steps": 30}]'

The coarse stage and early-stopping options it tries exist in CollectionFitConfig at commit 90fd2e6
(git checkout 90fd2e6 to rerun them).  Each identity's photo 0 is the target, its set the six photos.
"""

import json
import sys
import time

import torch

from lap_model.compare import MediaPipeRow, ModelRow, compare, targets_from_evalset
from lap_model.config import CollectionFitConfig
from lap_model.reconstruct import load_model


class TimedRow(ModelRow):
    seconds = 0.0

    def predict(self, target):
        started = time.perf_counter()
        result = super().predict(target)
        self.seconds += time.perf_counter() - started
        return result


def main() -> None:
    torch.set_num_threads(1)
    identities, configs = int(sys.argv[1]), json.loads(sys.argv[2])
    model = load_model().model
    targets = targets_from_evalset("runs/testset/synthetic_heldout", 6, identities)[::6]
    rows = [MediaPipeRow()]
    rows += [TimedRow(model, json.dumps(c), 6, fit=CollectionFitConfig(**c)) for c in configs]
    summaries = compare(targets, rows)
    for summary, row in zip(summaries[1:], rows[1:], strict=True):
        print(f"{row.name:60s} SIDE {summary['side_x1e2'][0]:.4f} MAD {summary['mad_deg'][0]:.3f} "
              f"{row.seconds / len(targets):.2f} s/target")
    peer = summaries[0]
    print(f"MediaPipe SIDE {peer['side_x1e2'][0]:.4f} MAD {peer['mad_deg'][0]:.3f} n={len(targets)}")


if __name__ == "__main__":
    main()
