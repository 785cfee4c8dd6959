"""Forward + backward time of ``Renderer.render`` on this machine, for smooth and rough canonical depth.

Run: ``OMP_NUM_THREADS=2 python benchmarks/bench_renderer.py [--repeats N] [--threads T]``.
Prints one line per case: batch, canonical size -> output size, depth kind, then the median wall time and
the median process CPU time (all threads) of one forward + backward pass.  On a shared machine the CPU time
is the steadier of the two.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import torch

from lap_model.config import RendererConfig
from lap_model.renderer import Renderer

CASES = ((16, 64, 64), (4, 64, 128), (4, 128, 128), (1, 256, 256), (1, 64, 256))


def canonical_depth(batch: int, size: int, rough: bool, cfg: RendererConfig, gen: torch.Generator):
    """A face-like bump (smooth) or uniform noise over the whole depth range (rough), [B, H, W]."""
    if rough:
        return cfg.min_depth + (cfg.max_depth - cfg.min_depth) * torch.rand(batch, size, size, generator=gen)
    y, x = torch.meshgrid(torch.linspace(-1, 1, size), torch.linspace(-1, 1, size), indexing="ij")
    bump = torch.exp(-(x**2 + (1.3 * y) ** 2) * 2.5)
    return (1.05 - 0.12 * bump).expand(batch, size, size).contiguous()


def time_case(
    renderer: Renderer, batch: int, size: int, out_size: int, rough: bool, repeats: int
) -> tuple[float, float]:
    gen = torch.Generator().manual_seed(0)
    cfg = renderer.cfg
    depth = canonical_depth(batch, size, rough, cfg, gen).requires_grad_()
    albedo = (torch.rand(batch, 3, size, size, generator=gen) * 2 - 1).requires_grad_()
    light = (torch.rand(batch, 4, generator=gen) * 2 - 1).requires_grad_()
    view = ((torch.rand(batch, 6, generator=gen) * 2 - 1) * (30 / 60)).requires_grad_()  # up to 30 degrees
    wall, cpu = [], []
    for _ in range(repeats + 1):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = renderer.render(albedo, depth, light, view, out_size)
        loss = (result.image - 0.1).abs().mean() + result.view_depth.mean()
        loss.backward()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
        assert all(math.isfinite(float(t.grad.abs().sum())) for t in (depth, albedo, light, view))
    # The first run warms caches and the allocator.
    return statistics.median(wall[1:]), statistics.median(cpu[1:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: leave the default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    renderer = Renderer(RendererConfig())
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, float32, forward+backward of render"
    )
    for batch, size, out_size in CASES:
        for rough in (False, True):
            wall, cpu = time_case(renderer, batch, size, out_size, rough, args.repeats)
            kind = "rough " if rough else "smooth"
            print(
                f"batch {batch:2d}  {size:3d} -> {out_size:3d}  {kind}  "
                f"wall {wall * 1000:7.1f} ms   cpu {cpu * 1000:7.1f} ms"
            )


if __name__ == "__main__":
    main()
