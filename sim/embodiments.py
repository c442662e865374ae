"""Which simulator drives `reoi bench` and `reoi demo` for a spec: spec name -> simulator functions.

Serving code never imports sim/; only the benchmark and the demo ask here. An embodiment names its
trial maker (sim.bench.trials.Trial), its demo scene and its default distractor file. Specs without an
entry (e.g. a YAML copy of the kitchen's with another name) use the kitchen's simulator.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

SIM_DIR = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Embodiment:
    name: str
    trials: str            # "module:function" of make_trial(index, seed, specs, plans, horizon) -> Trial
    demo: str              # "module:function" of demo_scene(seed, plans, steps, distractor_file)
    distractors: Path      # default distractor file
    demo_seed: int

    def _load(self, ref: str) -> Callable:
        module, _, func = ref.partition(":")
        return getattr(importlib.import_module(module), func)

    @property
    def make_trial(self) -> Callable:
        return self._load(self.trials)

    @property
    def demo_scene(self) -> Callable:
        return self._load(self.demo)


EMBODIMENTS = {
    "kitchen": Embodiment("kitchen", "sim.bench.trials:make_trial", "sim.bench.trials:demo_scene",
                          SIM_DIR / "distractors" / "default.json", demo_seed=2),
    "push": Embodiment("push", "sim.push.trials:make_trial", "sim.push.trials:demo_scene",
                       SIM_DIR / "push" / "distractors" / "default.json", demo_seed=1),
}


def embodiment(spec_name: str) -> Embodiment:
    """The simulator of spec `spec_name` (the kitchen's for any spec without its own)."""
    return EMBODIMENTS.get(spec_name, EMBODIMENTS["kitchen"])


def current() -> Embodiment:
    """The embodiment of the spec this process runs with (REOI_SPEC, default kitchen)."""
    from shared.settings import get_settings
    from shared.spec import spec_of

    return embodiment(spec_of(get_settings()).name)
