"""sbdata: a fast, batched re-implementation of Google sbsim's SB1 building for HVAC RL."""

__version__ = "0.1.0"
