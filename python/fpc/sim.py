"""fpc's MuJoCo tabletop suite (pick_place, stack, put_in, drawer), gymnasium-style:
env = fpc.sim.make("drawer", seed=0); obs, info = env.reset(); obs, reward, terminated,
truncated, info = env.step(action). Observations: {"image_0": uint8 [S, S, 3] (third person),
"image_1": (wrist), "state": [x, y, z, roll, pitch, yaw, closure], "commanded_position",
"workspace", "prompt"}; actions: fpc's 7-D end-effector delta, gripper 1 = closed."""
from fpc._fpc import sim as _sim

Env = _sim.Env
make = _sim.make

__all__ = ["Env", "make"]
