"""fpc on SIMPLER's WidowX tasks (the spoon on the towel, the carrot on the plate, the green block on
the yellow block, the eggplant in the basket), where the paper measured its ablations. Runs on
.venv-simpler's python (scripts/setup.sh --simpler: SAPIEN 2.2.2, SimplerEnv and
ManiSkill2_real2sim from $FPC_PEERS/simpler), rendering on the CPU through SwiftShader and fpc's
Vulkan layer (src/simpler/features_layer.cc). Modules: env (making a task's env, the stand-in
table, the WidowX's units), expert (the scripted expert with privileged state), loop (SimplerEnv's
policy interface around fpc.Controller, and its evaluation loop), record (demos as RLDS), evaluate
(Table 7's configurations), runs (--tasks, resumable runs); __main__ is the command line.
Importing the package imports neither SAPIEN nor SimplerEnv: make() does.
"""
from .env import EPISODES, ON_TABLE, TASKS, SimplerError, fpc_observation, make, to_simpler_action
from .expert import Expert
from .loop import BareExpert, ExpertPolicy, FpcInference, run_episode

__all__ = ["EPISODES", "ON_TABLE", "TASKS", "SimplerError", "fpc_observation", "make", "to_simpler_action", "Expert",
           "BareExpert", "ExpertPolicy", "FpcInference", "run_episode"]
