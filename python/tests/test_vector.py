"""``locomotion_gym.VectorEnv`` against Gymnasium's own ``SyncVectorEnv`` over our single envs:
the same observations, rewards, flags and infos, step for step, in next-step and same-step
autoreset, with per-instance seeds, masked resets, and ``make_vec``."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import locomotion_gym

K = 3


def reference(env_id, mode, **kwargs):
    fns = [lambda: gym.make(f"locomotion/{env_id}", **kwargs) for _ in range(K)]
    return gym.vector.SyncVectorEnv(fns, autoreset_mode=mode)


def assert_infos_equal(ours, theirs, skip=()):
    keys = {k for k in theirs if k not in skip and not k.startswith("_final")}
    assert {k for k in ours if k not in skip and not k.startswith("_final")} == keys
    for k in keys:
        if isinstance(theirs[k], dict):
            assert_infos_equal(ours[k], theirs[k])
        elif theirs[k].dtype == object:
            for a, b, m in zip(ours[k], theirs[k], theirs["_" + k]):
                if m:
                    np.testing.assert_array_equal(a, b)
        else:
            mask = theirs["_" + k] if not k.startswith("_") else np.ones(K, bool)
            np.testing.assert_array_equal(np.asarray(ours[k])[mask], np.asarray(theirs[k])[mask], err_msg=k)


@pytest.mark.parametrize("env_id", ["Hopper-v5", "InvertedPendulum-v4", "Ant-v5"])
def test_next_step_autoreset_matches_gymnasiums_sync_vector_env(env_id):
    ours = gym.make_vec(f"locomotion/{env_id}", num_envs=K)
    assert isinstance(ours, locomotion_gym.VectorEnv)
    assert ours.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    theirs = reference(env_id, AutoresetMode.NEXT_STEP)
    o1, i1 = ours.reset(seed=4)
    o2, i2 = theirs.reset(seed=4)
    np.testing.assert_array_equal(o1, o2)
    assert_infos_equal(i1, i2)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(150):
        a = rng.uniform(-2, 2, ours.action_space.shape).astype(np.float32).astype(np.float64)
        r1, r2 = ours.step(a), theirs.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x, y)
        assert_infos_equal(r1[4], r2[4])
        ended += int(np.sum(r1[2] | r1[3]))
    if env_id.startswith("InvertedPendulum"):
        assert ended >= K, "episodes ended and were reset"


def test_same_step_autoreset_matches_gymnasiums_sync_vector_env():
    env_id = "InvertedPendulum-v5"
    ours = locomotion_gym.VectorEnv(env_id, K, autoreset_mode=AutoresetMode.SAME_STEP)
    theirs = reference(env_id, AutoresetMode.SAME_STEP)
    ours.reset(seed=1)
    theirs.reset(seed=1)
    rng = np.random.default_rng(1)
    finals = 0
    for _ in range(100):
        a = rng.uniform(-3, 3, ours.action_space.shape).astype(np.float32).astype(np.float64)
        r1, r2 = ours.step(a), theirs.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x, y)
        if "final_obs" in r2[4]:
            finals += 1
            np.testing.assert_array_equal(r1[4]["_final_obs"], r2[4]["_final_obs"])
            for i in np.flatnonzero(r2[4]["_final_obs"]):
                np.testing.assert_array_equal(r1[4]["final_obs"][i], r2[4]["final_obs"][i])
            assert_infos_equal(r1[4]["final_info"], r2[4]["final_info"])
        else:
            assert "final_obs" not in r1[4]
    assert finals > 0, "no episode ended: the test checks too little"


def test_seeds_masks_and_bad_input():
    env_id = "Hopper-v4"
    v = locomotion_gym.VectorEnv(env_id, K, threads=2)
    obs, _ = v.reset(seed=10)
    for i in range(K):
        single, _ = gym.make(f"locomotion/{env_id}").reset(seed=10 + i)
        np.testing.assert_array_equal(obs[i], single)
    for _ in range(3):
        v.step(np.zeros(v.action_space.shape))
    before = v.step(np.zeros(v.action_space.shape))[0]
    after, _ = v.reset(seed=20, options={"reset_mask": np.array([False, True, False])})
    single, _ = gym.make(f"locomotion/{env_id}").reset(seed=21)
    np.testing.assert_array_equal(after[1], single)
    np.testing.assert_array_equal(after[[0, 2]], before[[0, 2]])
    with pytest.raises(ValueError, match="reset_mask"):
        v.reset(options={"reset_mask": [True]})
    with pytest.raises(ValueError, match="actions of shape"):
        v.step(np.zeros((K, 2)))
    with pytest.raises(ValueError, match="not a finite number"):
        v.step(np.full(v.action_space.shape, np.nan))
    with pytest.raises(ValueError, match="Hoper"):
        locomotion_gym.VectorEnv("Hoper-v4", 2)
    with pytest.raises(ValueError, match="num_envs"):
        locomotion_gym.VectorEnv(env_id, 0)


def test_thread_count_does_not_change_results():
    a = locomotion_gym.VectorEnv("Ant-v4", 8, threads=1)
    b = locomotion_gym.VectorEnv("Ant-v4", 8, threads=2)
    np.testing.assert_array_equal(a.reset(seed=3)[0], b.reset(seed=3)[0])
    rng = np.random.default_rng(2)
    for _ in range(20):
        act = rng.uniform(-1, 1, a.action_space.shape)
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
