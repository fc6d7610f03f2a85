"""Markov-chain presets, by name: the lecture's weather chains.

:mod:`bellmanrl.envs` registers them; ``make_chain("Weather")`` returns a :class:`~bellmanrl.mdp.chain.MarkovChain`; ``bellmanrl chain
Weather --steps 2`` prints its distributions.
"""

from __future__ import annotations

from bellmanrl.mdp.chain import MarkovChain

__all__ = ["weather", "weather_windy"]


def weather() -> MarkovChain:
    """Weather: sunny, rainy, cloudy; rows [0.2 0.6 0.2], [0.3 0 0.7], [0.5 0 0.5].

    Irreducible and aperiodic; its stationary distribution is (0.3521, 0.2113, 0.4366) =
    (25, 15, 31) / 71.
    """
    P = [
        [0.2, 0.6, 0.2],
        [0.3, 0.0, 0.7],
        [0.5, 0.0, 0.5],
    ]
    return MarkovChain(P, state_labels=["sunny", "rainy", "cloudy"], name="Weather")


def weather_windy() -> MarkovChain:
    """WeatherWindy: cloudy, rainy, windy; P(rainy|cloudy)=0.7, P(windy|cloudy)=0.3,
    P(rainy|rainy)=0.8, P(cloudy|rainy)=0.2, P(rainy|windy)=1.0.

    Irreducible and aperiodic; stationary distribution (0.1587, 0.7937, 0.0476) = (10, 50, 3) / 63.
    """
    P = [
        [0.0, 0.7, 0.3],
        [0.2, 0.8, 0.0],
        [0.0, 1.0, 0.0],
    ]
    return MarkovChain(P, state_labels=["cloudy", "rainy", "windy"], name="WeatherWindy")

