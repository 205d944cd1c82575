"""d3rlpy, imported quietly, and replay buffers whose action space is never guessed.

d3rlpy depends on gym 0.26, whose import prints a four-line "Gym has been unmaintained" notice to
stderr, and d3rlpy logs INFO lines through structlog whenever it builds a buffer; both land on top of
sbdata's progress bars. `import_d3rlpy` imports it once with that notice swallowed and structlog
filtered to warnings. d3rlpy also guesses a buffer's action space from the action values (all -1.0
reads as DISCRETE with one action); `replay_buffer` states it: CONTINUOUS, two actions.
"""

from __future__ import annotations

import contextlib
import io
import logging
import sys

ACTION_SIZE = 2  # supply-water and supply-air setpoints


def import_gym_quietly() -> None:
    """Import gym 0.26 (if installed) with its notice swallowed: d3rlpy and stable-baselines3 import it."""
    if "gym" not in sys.modules:
        with contextlib.redirect_stderr(io.StringIO()), contextlib.suppress(ImportError):
            import gym  # noqa: F401


def import_d3rlpy():
    """The d3rlpy module, imported without gym's notice and with structlog below WARNING muted."""
    global _QUIET
    import_gym_quietly()
    import d3rlpy

    if not _QUIET:
        import structlog

        structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
        _QUIET = True
    return d3rlpy


_QUIET = False


def replay_buffer(episodes: list, capacity: int | None = None, env=None):
    """A d3rlpy `ReplayBuffer` of `episodes`: FIFO of `capacity` transitions (else infinite), continuous
    with 2 actions. An empty buffer needs `env` for its signatures."""
    d3rlpy = import_d3rlpy()
    from d3rlpy.dataset import FIFOBuffer, InfiniteBuffer, ReplayBuffer

    return ReplayBuffer(
        InfiniteBuffer() if capacity is None else FIFOBuffer(capacity),
        episodes=list(episodes) or None,
        env=env,
        action_space=d3rlpy.ActionSpace.CONTINUOUS,
        action_size=ACTION_SIZE,
    )
