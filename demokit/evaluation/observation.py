"""Observations for a policy, built with the Layout of the data it was trained on.

ManiSkill's flat ``state`` observation -> ``Layout.pack`` -> ``observation.state`` /
``observation.environment_state``: exactly the packing the export used, so a reset observation equals the
exported first frame of a demo with the same seed.
"""

from __future__ import annotations

import numpy as np

from demokit.errors import BadInput
from demokit.layout import GROUPS, Layout, task_fields


def layout_for_env(layout: Layout, env_id: str) -> Layout:
    """``layout`` itself when it covers ``env_id``; else the same layout extended by ``env_id`` when every one
    of the env's fields already has a place (same sizes, nothing moves); else a clear refusal."""
    if env_id in layout.tasks:
        return layout
    covered = ", ".join(layout.env_ids)
    fix = (
        f"export the training data with `--pad-to {','.join([*layout.env_ids, env_id])}` and train on that, "
        f"or evaluate on {covered}"
    )
    if layout.align != "fields":
        raise BadInput(
            f"the policy's layout ({layout.align} alignment over {covered}) does not cover {env_id}: {fix}"
        )
    tf = task_fields(env_id)
    extended = Layout.build([*layout.tasks.values(), tf], layout.align, layout.action_dims)
    grown = {g: (layout.sizes[g], extended.sizes[g]) for g in GROUPS if extended.sizes[g] != layout.sizes[g]}
    if grown:
        known = {p.field for e in layout.env_ids for p in layout.placements[e]}
        missing = [f"{f.name} ({f.size})" for f in tf.fields if f.name not in known]
        raise BadInput(
            f"the policy's layout (over {covered}) cannot hold {env_id}'s state: "
            f"{', '.join(missing) or 'fields of another size'} have no place in it "
            f"({', '.join(f'{g} {a} -> {b} dims' for g, (a, b) in grown.items())}): {fix}"
        )
    return extended


class ObservationBuilder:
    """Packs one env's flat state observations into the policy's input groups."""

    def __init__(self, layout: Layout, env_id: str, input_shapes: dict[str, tuple[int, ...]] | None = None):
        self.env_id = env_id
        self.layout = layout_for_env(layout, env_id)
        for g, shape in (input_shapes or {}).items():
            if g in self.layout.sizes and tuple(shape) != (self.layout.sizes[g],):
                raise BadInput(
                    f"the policy expects {g} of shape {tuple(shape)} but its layout gives "
                    f"({self.layout.sizes[g]},): the checkpoint and its run's layout.json disagree"
                )

    def build(self, flat_states) -> dict[str, np.ndarray]:
        """(B, D_task) flat states of B envs (numpy or torch; (D_task,) for one) -> {group: (B, size)}."""
        arr = flat_states.cpu().numpy() if hasattr(flat_states, "cpu") else np.asarray(flat_states)
        return self.layout.pack(self.env_id, arr.reshape(-1, arr.shape[-1]))  # type: ignore[return-value]

    def build_one(self, flat_state) -> dict[str, np.ndarray]:
        return {g: v[0] for g, v in self.build(flat_state).items()}
