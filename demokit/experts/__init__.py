"""Experts that generate demonstrations (scripted waypoint controllers, PPO policies) and the generator."""

from demokit.experts.base import (
    EXPERTS,
    Expert,
    ExpertFailure,
    make_expert,
    parse_spec,
    register_expert,
    state_obs,
)

__all__ = ["EXPERTS", "Expert", "ExpertFailure", "make_expert", "parse_spec", "register_expert", "state_obs"]
