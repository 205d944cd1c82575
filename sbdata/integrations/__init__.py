"""Adapters that let other RL libraries take sbdata's environments as they are."""
