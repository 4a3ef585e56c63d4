"""Optimal control: the physical limit of an episode, the MPC, the planner of afsmc_plan, and the
solver plumbing they share (casadi and IPOPT, the solve cache, the interruptible worker)."""
