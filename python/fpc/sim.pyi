from typing import Sequence

from fpc._fpc import sim as _sim

Env = _sim.Env

def make(task: str, seed: int = 0, variant: bool = False, image_size: int = 128,
         cameras: Sequence[str] = ("image_0", "image_1")) -> _sim.Env: ...
