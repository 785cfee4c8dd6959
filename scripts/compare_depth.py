"""The depth comparison of issue 9, side by side on the same pixels (lap_model/compare.py).

    python scripts/make_testset.py runs/testset
    python scripts/compare_depth.py runs/testset/synthetic_heldout [--weights W] [--checkpoint C] [--json OUT]

Rows: MediaPipe's face mesh alone; the landmark prior alone (1 and 6 photos); LAP with the prior at
1, 2, 4 and 6 photos; LAP without the prior (the registered ``lap-noprior`` model, the paper-pure
LAP of v0.1.0); extra models given with ``--row NAME=WEIGHTS``.  Prints a Markdown table.
"""

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from lap_model.compare import (  # noqa: E402
    MediaPipeRow,
    ModelRow,
    PriorRow,
    compare,
    format_table,
    targets_from_evalset,
)


def _model(weights=None, checkpoint=None):
    """A LAPModel from a weights file (default: the shipped model) or a training checkpoint."""
    if checkpoint:
        from lap_model.config import ModelConfig, from_dict
        from lap_model.model import LAPModel
        from lap_model.train import CheckpointIO

        state, _, _, meta = CheckpointIO.load(Path(checkpoint))
        model = LAPModel(from_dict(json.loads(meta["config"])["model"], ModelConfig))
        model.load_state_dict(state)
        return model.eval()
    from lap_model.reconstruct import load_model

    return load_model(weights).model


def _registered_path(model_id):
    from lap_model.weights import REGISTRY_PATH

    entry = json.loads(REGISTRY_PATH.read_text())[model_id]
    return REGISTRY_PATH.parent / entry["file"]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset")
    p.add_argument("--weights", default=None, help="the LAP-with-prior model (default: the shipped one)")
    p.add_argument("--checkpoint", default=None, help="score a training checkpoint instead")
    p.add_argument("--baseline", default="lap-noprior", help="registered model id of LAP without the prior")
    p.add_argument("--row", action="append", default=[], help="NAME=WEIGHTS, another model (1 photo)")
    p.add_argument("--max-identities", type=int, default=None)
    p.add_argument("--photos", default="1,2,4,6")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    torch.set_num_threads(2)
    counts = [int(k) for k in args.photos.split(",")]
    ours = _model(args.weights, args.checkpoint)
    rows = [MediaPipeRow(), PriorRow(1), PriorRow(max(counts))]
    rows += [ModelRow(ours, f"LAP with the landmark prior, {k} photo(s)", k) for k in counts]
    if args.baseline:
        baseline = _model(str(_registered_path(args.baseline)))
        rows.append(ModelRow(baseline, "LAP without the prior (lap-noprior), 1 photo", 1))
    for spec in args.row:
        name, weights = spec.split("=", 1)
        rows.append(ModelRow(_model(weights), name, 1))
    start = time.time()
    targets = targets_from_evalset(args.dataset, max(counts), args.max_identities)
    table = compare(targets, rows)
    print(format_table(table, len(targets)))
    print(f"({time.time() - start:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(table, indent=2))


if __name__ == "__main__":
    main()
