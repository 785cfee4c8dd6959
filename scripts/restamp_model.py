"""Register a shipped weights file's tensors under another id (a comparison row that outlives a new default).

    python scripts/restamp_model.py lap_model/weights/lap_default.safetensors --id lap-canonical-0.9.0 \\
        --out lap_model/weights/lap_canonical_090.safetensors --description "..."

The tensors, config and recipe are copied unchanged (the file is checked on load); only the stamp's
model id differs, so the registry can hold both the new default and the model it replaced.
"""

import argparse
import sys
from pathlib import Path

from lap_model.weights import load_model_file, register_model, save_model_file


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", type=Path)
    p.add_argument("--id", required=True)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--description", required=True)
    p.add_argument("--overwrite", action="store_true")
    args = p.parse_args(argv)
    state, meta = load_model_file(args.source)
    save_model_file(args.out, state, meta.config, recipe=meta.recipe, model_id=args.id,
                    overwrite=args.overwrite)  # fmt: skip
    entry = register_model(args.id, args.out, args.description)
    print(f"registered {args.out} as {entry.model_id}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
