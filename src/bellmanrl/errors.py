"""Named exceptions of bellmanrl.

Every error a user can cause is a subclass of :class:`BellmanRLError`; the CLI turns
each into one line on stderr and a non-zero exit. Messages say what was wrong and
where (which state, action, row or field), in the spirit of pymdptoolbox's
``StochasticError`` but raised, never asserted.
"""

from __future__ import annotations


class BellmanRLError(Exception):
    """Base class of every error bellmanrl raises on bad input."""


class ModelError(BellmanRLError, ValueError):
    """A Markov decision process or chain is malformed."""


class ShapeError(ModelError):
    """An array has the wrong number of dimensions or the wrong size."""


class ProbabilityError(ModelError):
    """A transition probability is negative, NaN or infinite."""


class StochasticError(ModelError):
    """A row of transition probabilities does not sum to one."""


class DiscountError(ModelError):
    """The discount factor lies outside [0, 1]."""


class RewardError(ModelError):
    """A reward is NaN or infinite."""


class TerminalRewardError(ModelError):
    """A terminal state has a non-zero reward on an outgoing transition."""


class ModelFileError(BellmanRLError):
    """A model, policy or episodes file cannot be read; the message names the row."""


class PolicyError(BellmanRLError, ValueError):
    """A policy does not fit the model (wrong length, unknown action, bad distribution)."""


class ConfigError(BellmanRLError, ValueError):
    """A configuration value is out of range or of the wrong type."""


class UnknownEnvironmentError(BellmanRLError, KeyError):
    """No environment, chain or preset is registered under that name."""

    def __str__(self) -> str:  # KeyError quotes its message; we want it plain.
        return str(self.args[0]) if self.args else ""


class UnknownAlgorithmError(BellmanRLError, KeyError):
    """No algorithm is registered under that name."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class ImproperPolicyError(BellmanRLError):
    """Under gamma = 1 a policy never reaches a terminal state, so its values diverge."""


class ConvergenceError(BellmanRLError):
    """A solver could not reach the asked accuracy within its iteration budget."""


class CheckpointError(BellmanRLError):
    """A checkpoint or run folder is missing, corrupt, or from another program."""


class SpaceError(BellmanRLError, ValueError):
    """An environment's observation or action space is not one the algorithm can use (e.g. continuous)."""


class MultichainError(ModelError):
    """An average-reward solver met a policy with two or more recurrent classes (a multichain model)."""


def unknown_fields_error(unknown, known, what: str) -> ConfigError:
    """A one-line :class:`ConfigError` for unknown field names, naming the closest valid one.

    ``unknown`` and ``known`` are field names; ``what`` says whose fields they are ("ppo",
    "TabularConfig"). The closest known name comes from :func:`difflib.get_close_matches`, so
    a misspelled ``learning_rat`` is answered with ``learning_rate``.
    """
    import difflib

    unknown, known = sorted(unknown), sorted(known)
    hints = []
    for name in unknown:
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
        hints.append(f"{name!r} (did you mean {close[0]!r}?)" if close else repr(name))
    return ConfigError(f"unknown hyperparameter{'s' if len(unknown) > 1 else ''} {', '.join(hints)} for {what}; "
                       f"known: {', '.join(known)}")


class ResourceLimitError(BellmanRLError, ValueError):
    """A request would need more memory than the machine has available (the message gives the estimate)."""
