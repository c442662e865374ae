"""Frames of other camera sizes through a live stack: does a 224x224 or 480x640 frame of a scene get the
decision of its 64x64 frame? One line per scene, then per size the agreement with the 64x64 answer, what
really happens when the selected plan runs in the simulator (good: task done without a collision;
collision; fails; or escalate), and the median gateway time.

    python -m sim.bench.camera_sizes --scenes 10        # seeds 0..9 of default.json, K=8 plans of T=8

The large frames are rendered by the simulator at that size (sim.views.camera_view), the plans are the
demo's sampler's; the robot API is called with reoi.client (the stack: reoi.stack.Stack, embedded backends).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from collections import Counter
from pathlib import Path

SIZES = ((64, 64), (224, 224), (480, 640))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=10, help="scene seeds 0..N-1")
    args = parser.parse_args()

    from reoi.client import Client
    from reoi.demo import make_scene
    from reoi.registry import SERVICES
    from reoi.stack import Stack, free_port
    from sim.views import camera_view

    out = Path(tempfile.mkdtemp(prefix="reoi-camera-sizes-"))
    stack = Stack(SERVICES, ports={name: free_port() for name in SERVICES}, log_dir=out / "logs",
                  env={"REOI_RECORD_DIR": str(out / "decisions"), "REOI_DEFAULT_DEADLINE_MS": "300000",
                       "REOI_STAGE_TIMEOUT_S": "120"}, ready_timeout_s=300)
    same = {size: [0, 0] for size in SIZES[1:]}              # [same decision, same decision and plan]
    total_ms = {size: [] for size in SIZES}
    outcomes = {size: Counter() for size in SIZES}
    with stack, Client(stack.urls["gateway"], api_key=stack.api_key, timeout=300) as client:
        for seed in range(args.scenes):
            scene = make_scene(seed=seed)
            answers = {}
            for height, width in SIZES:
                frame = scene.observation if height == 64 else camera_view(scene.sim, height, width)
                answers[height, width] = a = client.select(observation=frame, plans=scene.plans, proprio=scene.proprio)
                total_ms[height, width].append(a.timings_ms["total"])
            truth = [_outcome(record) for _, record in scene.true_futures()]
            for size, a in answers.items():
                outcomes[size][truth[a.selected] if a.execute else "escalate"] += 1
            small = answers[SIZES[0]]
            line = [f"seed {seed}:"] + [f"{h}x{w} {a.decision} {a.selected} ({truth[a.selected] if a.execute else '-'})"
                                        for (h, w), a in answers.items()]
            print("  ".join(line), flush=True)
            for size in SIZES[1:]:
                same[size][0] += answers[size].decision == small.decision
                same[size][1] += (answers[size].decision, answers[size].selected) == (small.decision, small.selected)
    for size in SIZES:
        h, w = size
        agree = "" if size == SIZES[0] else (f", same decision {same[size][0]}/{args.scenes}, same decision and "
                                             f"plan {same[size][1]}/{args.scenes}")
        print(f"{h}x{w}: median gateway total {statistics.median(total_ms[size]):.0f} ms{agree}; selected plan in the "
              f"simulator: {dict(sorted(outcomes[size].items()))}")


def _outcome(record) -> str:
    return "collision" if record.collision else "good" if record.success else "fails"


if __name__ == "__main__":
    main()
