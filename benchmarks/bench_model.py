"""Model benchmark: forward time and peak memory per image, and one training step, for the default
width and the official LAP width side by side in the same run.

    python benchmarks/bench_model.py            # both widths
    python benchmarks/bench_model.py --quick    # fewer repeats

Each measurement runs in its own subprocess so that ru_maxrss is that configuration's peak.
Targets (2-core CPU): all networks for one photo at 128 px <= 0.25 s, six photos <= 2.5x one photo,
the renderer <= 1/5 of a training step at 64 px.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WIDTHS = {"default": {}, "official": {"nf": 64, "zdim": 512, "agg_channels": 512}}


def child(spec: dict) -> dict:
    import resource
    import time

    import torch

    sys.path.insert(0, str(ROOT))
    from lap_model.config import ModelConfig, NetworkConfig, StageConfig, from_dict
    from lap_model.model import LAPModel
    from lap_model.networks import count_parameters
    from lap_model.renderer import Renderer

    torch.set_num_threads(spec["threads"])
    torch.manual_seed(0)
    net = NetworkConfig(**{**WIDTHS[spec["width"]], "target_sizes": (spec["res"],)})
    model = LAPModel(ModelConfig(network=net))
    result = {"params_M": count_parameters(model) / 1e6}
    reps = spec["reps"]
    if spec["kind"] == "forward":
        model.eval()
        photos = torch.rand(1, spec["n"], 3, 64, 64) * 2 - 1
        with torch.no_grad():
            model(photos, resolution=spec["res"], render_set=False)  # warm-up
            t = time.perf_counter()
            for _ in range(reps):
                model(photos, resolution=spec["res"], render_set=False)
        result["seconds"] = (time.perf_counter() - t) / reps
    else:  # one training step of stage "joint" at 64 px, and the renderer's share of it
        from lap_model.config import Config
        from lap_model.train import stage_losses

        cfg = from_dict({"model": {"network": {**WIDTHS[spec["width"]], "target_sizes": [64]}}}, Config)
        b, n = spec["batch"], spec["n"]
        batch = {
            "photos": torch.rand(b, n, 3, 64, 64) * 2 - 1,
            "set_mask": torch.ones(b, n, dtype=torch.bool),
            "regions": torch.ones(b, n, 64, 64, dtype=torch.uint8),
        }
        opt = torch.optim.Adam(model.parameters(), 1e-4)
        stage = StageConfig("joint", 10)
        times = []
        for i in range(reps + 1):
            t = time.perf_counter()
            total, _, _ = stage_losses(model, batch, stage, cfg, 0.0)
            opt.zero_grad()
            total.backward()
            opt.step()
            if i:
                times.append(time.perf_counter() - t)
        result["seconds"] = sum(times) / len(times)
        # the renderer alone, forward + backward, on the same number of images (set + target, both branches)
        r = Renderer(cfg.model.renderer)
        m = b * n + b
        alb = (torch.rand(2 * m, 3, 64, 64) * 2 - 1).requires_grad_()
        dep = (1 + 0.05 * torch.rand(2 * m, 64, 64)).requires_grad_()
        light, view = torch.rand(2 * m, 4) * 0.5, torch.rand(2 * m, 6) * 0.4 - 0.2
        rt = []
        for i in range(reps + 1):
            t = time.perf_counter()
            out = r.render(alb, dep, light, view)
            out.image.sum().backward()
            if i:
                rt.append(time.perf_counter() - t)
        result["renderer_seconds"] = sum(rt) / len(rt)
    result["peak_rss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return result


def run(spec: dict) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", json.dumps(spec)], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--child", help=argparse.SUPPRESS)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return 0
    reps = 2 if args.quick else 5
    print(f"{'width':9s} {'params':>8s} {'what':28s} {'s/call':>8s} {'s/photo':>8s} {'peak MB':>8s}")
    summary = {}
    for width in WIDTHS:
        for res in (64, 128, 256):
            for n in (1, 6):
                r = run(
                    {
                        "kind": "forward",
                        "width": width,
                        "res": res,
                        "n": n,
                        "reps": reps,
                        "threads": args.threads,
                    }
                )
                summary[(width, res, n)] = r["seconds"]
                print(
                    f"{width:9s} {r['params_M']:7.1f}M {f'forward {res}px N={n}':28s} {r['seconds']:8.3f} "
                    f"{r['seconds'] / n:8.3f} {r['peak_rss_MB']:8.0f}",
                    flush=True,
                )
        r = run(
            {
                "kind": "train",
                "width": width,
                "res": 64,
                "n": 4,
                "batch": 8 if width == "default" else 2,
                "reps": max(1, reps // 2),
                "threads": args.threads,
            }
        )
        share = r["renderer_seconds"] / r["seconds"]
        print(
            f"{width:9s} {r['params_M']:7.1f}M {'train step 64px B=' + ('8' if width == 'default' else '2') + ' N=4':28s}"  # noqa: E501
            f" {r['seconds']:8.3f} {'':8s} {r['peak_rss_MB']:8.0f}   renderer {r['renderer_seconds']:.3f}s "
            f"= {share:.0%} of the step",
            flush=True,
        )
    d, o = summary[("default", 128, 1)], summary[("official", 128, 1)]
    print(
        f"\none photo at 128 px: default {d:.3f}s vs official {o:.3f}s -> {o / d:.1f}x faster (target <= 0.25 s, >= 10x)"  # noqa: E501
    )
    six = summary[("default", 128, 6)] / d
    print(f"six photos / one photo at 128 px (default): {six:.2f}x (target <= 2.5x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
