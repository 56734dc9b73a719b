//! `VecEnv`'s next-step autoreset (Gymnasium 1.x's default) and masked reset, against single
//! envs stepped by hand: the step that ends an episode keeps its last observation, the next one
//! ignores its action and returns the reset's observation with reward 0; a masked reset resets
//! only the chosen instances, each with its own seed.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::{Autoreset, Env, VecEnv};

fn actions(rng: &mut ChaCha8Rng, env: &dyn Env, k: usize) -> Vec<f64> {
    let s = env.action_space();
    (0..k)
        .flat_map(|_| s.low.iter().zip(&s.high).map(|(l, h)| 2.0 * rng.random_range(*l..*h)).collect::<Vec<_>>())
        .collect()
}

#[test]
fn next_step_autoreset_matches_a_single_env_reset_by_hand() {
    // InvertedPendulum falls within a few dozen steps under large random actions.
    let id = "InvertedPendulum-v4";
    let mut single = robots::make_default(id).unwrap();
    let mut venv = VecEnv::builder(id).num_envs(1).autoreset(Autoreset::NextStep).build().unwrap();
    let (o, _) = single.reset(Some(4));
    assert_eq!(venv.reset(Some(4)), &o[..]);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut episodes = 0;
    for _ in 0..300 {
        let a = actions(&mut rng, single.as_ref(), 1);
        let s = single.step(&a).unwrap();
        assert_eq!(venv.step(&a).unwrap(), usize::from(s.terminated || s.truncated));
        assert_eq!((venv.obs(), venv.final_obs()), (&s.obs[..], &s.obs[..]), "the step's own observation");
        assert_eq!(
            (venv.rewards()[0], venv.terminated()[0], venv.truncated()[0]),
            (s.reward, s.terminated, s.truncated)
        );
        if s.terminated || s.truncated {
            episodes += 1;
            // The next step ignores its action (a NaN-free junk one) and resets.
            let (o, info) = single.reset(None);
            assert_eq!(venv.step(&vec![0.5; single.action_dim()]).unwrap(), 0);
            assert_eq!(venv.obs(), &o[..]);
            assert_eq!((venv.rewards()[0], venv.terminated()[0], venv.truncated()[0]), (0.0, false, false));
            assert_eq!(venv.infos()[0], info);
        }
    }
    assert!(episodes >= 3, "only {episodes} episodes ended: the test checks too little");
    assert_eq!(venv.episodes(), episodes);
}

#[test]
fn next_step_transitions_equal_same_step_ones() {
    let id = "Hopper-v5";
    let k = 4;
    let mut same = VecEnv::builder(id).num_envs(k).build().unwrap();
    let mut next = VecEnv::builder(id).num_envs(k).autoreset(Autoreset::NextStep).build().unwrap();
    same.reset(Some(9));
    next.reset(Some(9));
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // Per instance, the (reward, final_obs) of every real transition, in order.
    let mut a_log = vec![Vec::new(); k];
    let mut b_log = vec![Vec::new(); k];
    for _ in 0..400 {
        let a = actions(&mut rng, same.env(0), k);
        same.step(&a).unwrap();
        for i in 0..k {
            a_log[i].push((same.rewards()[i].to_bits(), same.final_obs_row(i).to_vec()));
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut queued: Vec<std::collections::VecDeque<Vec<f64>>> = vec![Default::default(); k];
    let mut pending = vec![false; k];
    while b_log.iter().map(Vec::len).min().unwrap() < 400 {
        // Replay each instance's own action stream: a reset step consumes none.
        let fresh = actions(&mut rng, next.env(0), k);
        let ad = next.action_dim();
        for i in 0..k {
            queued[i].push_back(fresh[i * ad..(i + 1) * ad].to_vec());
        }
        let a: Vec<f64> =
            (0..k).flat_map(|i| if pending[i] { vec![0.0; ad] } else { queued[i].pop_front().unwrap() }).collect();
        next.step(&a).unwrap();
        for i in 0..k {
            if pending[i] {
                pending[i] = false;
            } else {
                b_log[i].push((next.rewards()[i].to_bits(), next.final_obs_row(i).to_vec()));
                pending[i] = next.done(i);
            }
        }
    }
    for i in 0..k {
        assert_eq!(a_log[i][..], b_log[i][..400], "instance {i}");
    }
}

#[test]
fn a_masked_reset_resets_only_the_chosen_instances() {
    let id = "Ant-v5";
    let mut venv = VecEnv::builder(id).num_envs(3).build().unwrap();
    venv.reset(Some(20));
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..5 {
        let a = actions(&mut rng, venv.env(0), 3);
        venv.step(&a).unwrap();
    }
    let before = venv.obs().to_vec();
    venv.reset_masked(Some(10), &[false, true, false]).unwrap();
    let (o1, _) = robots::make_default(id).unwrap().reset(Some(11));
    assert_eq!(venv.obs_row(1), &o1[..], "instance 1 reset with seed 10 + 1");
    let d = venv.obs_dim();
    assert_eq!(venv.obs_row(0), &before[..d]);
    assert_eq!(venv.obs_row(2), &before[2 * d..]);
    let e = venv.reset_masked(None, &[true]).unwrap_err();
    assert!(e.to_string().contains("reset_mask"), "{e}");
}
