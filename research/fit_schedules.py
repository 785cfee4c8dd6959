"""Six-photo depth of the collection fit under other settings, scored side by side on the same pixels
(research: research/README.md, "Faster collection fits").

    python scripts/make_testset.py runs/testset
    OMP_NUM_THREADS=1 python research/fit_schedules.py '[{"zbuffer_every": 1}, {}]' --identities 12
    OMP_NUM_THREADS=1 python research/fit_schedules.py '[{"zbuffer_every": 1}, {}]' --all-targets \
        --set runs/testset/ict_pathtraced --jobs 2 --json out.json

Each row is a ``CollectionFitConfig`` (JSON overrides of the package's defaults).  By default each
identity's photo 0 is the target and its set the six photos; ``--all-targets`` takes every photo as
the target in turn, as ``lap-eval --compare`` does.  Options tried before (a coarse start, early
stopping) exist in CollectionFitConfig at commit 90fd2e6.
"""

import argparse
import json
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
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("configs", help="a JSON list of CollectionFitConfig overrides, one row each")
    parser.add_argument("--identities", type=int, default=30)
    parser.add_argument("--set", default="runs/testset/synthetic_heldout")
    parser.add_argument("--all-targets", action="store_true")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--json", help="write the rows' summaries here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = load_model().model
    targets = targets_from_evalset(args.set, 6, args.identities)
    targets = targets if args.all_targets else targets[::6]
    configs = json.loads(args.configs)
    rows = [MediaPipeRow()]
    rows += [TimedRow(model, json.dumps(c), 6, fit=CollectionFitConfig(**c)) for c in configs]
    summaries = compare(targets, rows, jobs=args.jobs)
    table = []
    for summary, row in zip(summaries, rows, strict=True):
        side, mad = summary["side_x1e2"][0], summary["mad_deg"][0]
        seconds = getattr(row, "seconds", 0.0) / len(targets)  # 0 when forked jobs did the work
        table.append({"row": getattr(row, "name", "MediaPipe"), "side_x1e2": side, "mad_deg": mad})
        print(f"{table[-1]['row']:60s} SIDE {side:.4f} MAD {mad:.3f} {seconds:.2f} s/target")
    print(f"n={len(targets)} targets of {args.set}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"set": args.set, "targets": len(targets), "rows": table}, f, indent=2)


if __name__ == "__main__":
    main()
