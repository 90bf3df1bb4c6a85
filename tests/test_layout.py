import numpy as np
import pytest
from fixture_files import FIXTURE

from demokit.episode import iter_leaves, slice_tree
from demokit.errors import BadInput
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.layout import ENV_STATE, PAD, STATE, Layout, layout_for, task_fields
from demokit.sim import make_env


def _replayed_obs(env_id: str, episode_index: int, t: int):
    """state_dict and flat state observations of a fixture step, set from its stored env state."""
    import torch

    with ManiSkillSource(FIXTURE[env_id]) as src:
        ep = src.read(src.records[episode_index])
    state = slice_tree(ep.env_states, slice(t, t + 1))
    out = {}
    for mode in ("state_dict", "state"):
        env = make_env(env_id, obs_mode=mode)
        env.reset(seed=ep.record.episode_seed)
        env.unwrapped.set_state_dict({k: _to_torch(v, torch) for k, v in state.items()})
        out[mode] = env.unwrapped.get_obs()
        env.close()
    sd = {name: np.asarray(v).reshape(-1) for name, v in iter_leaves(out["state_dict"])}
    return sd, np.asarray(out["state"]).reshape(1, -1)


def _to_torch(v, torch):
    return {k: _to_torch(x, torch) for k, x in v.items()} if isinstance(v, dict) else torch.from_numpy(v)


def test_task_sizes_from_state_dict():
    assert task_fields("PickCube-v1").size == 42
    assert task_fields("PushCube-v1").size == 35


@pytest.mark.parametrize("env_id", ["PickCube-v1", "PushCube-v1"])
@pytest.mark.parametrize("align", ["fields", "tail"])
def test_named_slices_equal_state_dict_and_pads_are_zero(env_id, align):
    layout = layout_for(["PickCube-v1", "PushCube-v1"], align)
    sd, flat = _replayed_obs(env_id, episode_index=3, t=20)
    packed = layout.pack(env_id, flat)
    assert packed[STATE].shape == (1, 18) and packed[ENV_STATE].shape == (1, 24)
    for name, value in sd.items():
        group, sl = layout.field_slice(env_id, name)
        np.testing.assert_allclose(packed[group][0, sl], value, rtol=0, atol=1e-6)
    for group in (STATE, ENV_STATE):
        pads = layout.padded_dims(env_id, group)
        assert np.all(packed[group][0, pads] == 0.0)
    np.testing.assert_array_equal(layout.unpack(env_id, packed), flat.astype(np.float32))


def test_fields_alignment_shares_indices_and_names_pads():
    layout = layout_for(["PickCube-v1", "PushCube-v1"], "fields")
    for field in ("agent/qpos", "extra/tcp_pose", "extra/goal_pos", "extra/obj_pose"):
        assert layout.field_slice("PickCube-v1", field) == layout.field_slice("PushCube-v1", field)
    push_names = layout.task_dim_names("PushCube-v1", ENV_STATE)
    assert push_names.count(PAD) == 7  # is_grasped (1) + tcp_to_obj_pos (3) + obj_to_goal_pos (3)
    assert layout.dim_names(ENV_STATE)[0] == "extra/is_grasped.0"


def test_tail_alignment_is_reference_zero_padding():
    layout = layout_for(["PickCube-v1", "PushCube-v1"], "tail")
    flat = np.arange(35, dtype=np.float32)[None] + 1
    vec = layout.pack_vector("PushCube-v1", flat)
    assert vec.shape == (1, 42)
    np.testing.assert_array_equal(vec[0, :35], flat[0])
    assert np.all(vec[0, 35:] == 0)


def test_layout_json_round_trip(tmp_path):
    layout = layout_for(["PickCube-v1", "PushCube-v1"], "fields", {"PickCube-v1": 4, "PushCube-v1": 4})
    back = Layout.read(layout.write(tmp_path / "layout.json"))
    assert back.to_dict() == layout.to_dict()


def test_wrong_shape_is_refused():
    layout = layout_for(["PushCube-v1"])
    with pytest.raises(BadInput, match="35"):
        layout.pack("PushCube-v1", np.zeros((2, 42)))


@pytest.mark.parametrize("obs_mode", ["none", "state_dict"])
def test_flat_state_whatever_obs_mode(obs_mode):
    from demokit.sim import flat_state

    ref = make_env("PushCube-v1", obs_mode="state")
    expected, _ = ref.reset(seed=5)
    env = make_env("PushCube-v1", obs_mode=obs_mode)
    env.reset(seed=5)
    got = flat_state(env)
    assert got.shape == (35,)  # goal and cube pose included although obs_mode hides them
    np.testing.assert_allclose(got, np.asarray(expected).reshape(-1), atol=1e-6)
    ref.close()
    env.close()
