"""A training run killed part-way, for the resume tests (imported by them, collected by none)."""

from __future__ import annotations


class Killed(RuntimeError):
    """Raised where a kill would have stopped the run."""


def train_until_killed(module, config, run, after_step: int) -> None:
    """Train ``module`` into ``run`` until the first episode that ends past ``after_step``, then stop
    as a kill would: its logs run past the last checkpoint, and nothing after that is written."""
    log_episode = run.log_episode

    def log_then_die(step, ret, length):
        log_episode(step, ret, length)
        if step > after_step:
            raise Killed

    run.log_episode = log_then_die
    try:
        module.train(config, run)
    except Killed:
        pass
    else:
        raise AssertionError(f"the run ended before step {after_step}")
    finally:
        run.close()
