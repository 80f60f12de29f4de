"""EVColdCycle-v0: the Gymnasium env, its observation/reward code, the vector env and baseline policies."""
