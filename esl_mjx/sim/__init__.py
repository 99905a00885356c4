"""The simulated writer: board mapping, IK (JAX; mink as reference), joint noise, MJX writer, closed loop, sim training."""
