//! The step is the hot path of every training run: on the MuJoCo engine it allocates nothing,
//! neither `Env::step_into` nor a vectorised step in which no episode ends (a reset draws its
//! noise into fresh vectors, once an episode). Checked by replay: a stretch of random actions is
//! run once, so that every buffer reaches the size this stretch needs (the constraint rows grow
//! with the contacts), then the same stretch again from the same state under a counting
//! allocator.
//!
//! The vectorised step is checked on one thread (the caller's), where every allocation would be
//! ours. On a rayon pool each step is a job injected into rayon's queue, which takes a new block
//! from the allocator every 63 jobs (crossbeam's `Injector`; steps 61, 124, 187, ... of a
//! 2-thread HalfCheetah run), and its workers allocate now and then as they park and steal:
//! rayon's, not the step's.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::{VecEnv, ENV_IDS};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Counts the allocations of the calling thread (the test harness's own threads allocate too).
struct Counting;
thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count_one() {
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every method forwards its arguments to the system allocator and returns its result,
// so the caller's contract is the system allocator's.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: the caller's arguments, as GlobalAlloc's contract gives them.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's arguments, as GlobalAlloc's contract gives them.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: the caller's arguments, as GlobalAlloc's contract gives them.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        // SAFETY: the caller's arguments, as GlobalAlloc's contract gives them.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations(f: impl FnOnce()) -> usize {
    let before = ALLOCS.with(Cell::get);
    f();
    ALLOCS.with(Cell::get) - before
}

const STEPS: usize = 60;

fn actions(dim: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..STEPS).map(|_| (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect()).collect()
}

/// `env.step_into` over a replayed stretch (up to the episode's end): allocations per step.
fn single_env(id: &str) -> Vec<usize> {
    single_env_with(id, &serde_json::Map::new())
}

/// [`single_env`] with keyword parameters.
fn single_env_with(id: &str, kwargs: &serde_json::Map<String, serde_json::Value>) -> Vec<usize> {
    let mut env = robots::make(id, kwargs).unwrap();
    env.reset(Some(7));
    let acts = actions(env.action_dim(), 1);
    let start = env.episode_state();
    let mut obs = Vec::with_capacity(env.obs_dim());
    let mut first_pass = Vec::new();
    for a in &acts {
        let s = env.step_into(a, &mut obs).unwrap();
        first_pass.push(obs.clone());
        if s.terminated || s.truncated {
            break;
        }
    }
    env.restore_episode_state(&start).unwrap();
    let mut counts = Vec::new();
    for (a, want) in acts.iter().zip(&first_pass) {
        counts.push(allocations(|| {
            env.step_into(a, &mut obs).unwrap();
        }));
        // On rapier the replay is near the first pass, not equal: its state goes in through the
        // joint coordinates (the last bit rounds) and its contact manifolds are rebuilt.
        if kwargs.is_empty() {
            assert_eq!(&obs, want, "{id}: the replay left the first pass's states");
        }
    }
    counts
}

/// A vectorised step of three instances on one thread over a replayed stretch: allocations of
/// each step in which no instance's episode ended.
fn vec_env(id: &str) -> Vec<usize> {
    let mut venv = VecEnv::builder(id).num_envs(3).threads(1).build().unwrap();
    venv.reset(Some(7));
    let flat: Vec<Vec<f64>> = actions(3 * venv.action_dim(), 2);
    let start = venv.snapshot();
    for a in &flat {
        venv.step(a).unwrap();
    }
    venv.restore(&start).unwrap();
    let mut counts = Vec::new();
    for a in &flat {
        let mut ended = 0;
        let n = allocations(|| ended = venv.step(a).unwrap());
        if ended == 0 {
            counts.push(n);
        }
    }
    counts
}

#[test]
fn a_step_on_the_mujoco_engine_allocates_nothing() {
    for id in ENV_IDS {
        let single = single_env(id);
        assert!(single.len() >= 5, "{id}: the stretch ended after {} steps", single.len());
        assert!(single.iter().all(|&n| n == 0), "{id}: Env::step_into allocated per step: {single:?}");
        let batch = vec_env(id);
        assert!(batch.len() >= 5, "{id}: only {} vectorised steps without a reset", batch.len());
        assert!(batch.iter().all(|&n| n == 0), "{id}: a vectorised step allocated: {batch:?}");
    }
}

/// The rapier engine is not allocation-free yet (issue 44, item 4: parry rebuilds a contact
/// manifold as its contacts come and go, and the new manifold grows its solver-contact list
/// again): the per-step counts, median over a replayed stretch, must not grow past twice what
/// was measured (2026-12-24, vendor patches 0001-0006, each robot's own substeps; the tree mass
/// matrix of patch 0005 and the reused buffers of 0006 took Humanoid-v4 from 197 to 2, Ant-v4
/// from 133 to 5, Hopper-v4 from 60 to 4, and the robots without contacts in the stretch to 0),
/// so that a change adding allocations to the hot path fails here. RK4 stepping (the seventh
/// session) detects the contacts at each of its four stages, so parry's new manifolds come four
/// times a step: Walker2d-v4 4 -> 16, Ant-v4 5 -> 20; the others, with no contacts in the
/// stretch or on substeps, as before. Printed with `-- --nocapture`.
#[test]
fn a_step_on_the_rapier_engine_allocates_no_more_than_measured() {
    const MEASURED: [(&str, usize); 7] = [
        ("InvertedPendulum-v4", 0),
        ("Hopper-v4", 4),
        ("Walker2d-v4", 16),
        ("HalfCheetah-v4", 5),
        ("Swimmer-v4", 0),
        ("Ant-v4", 20),
        ("Humanoid-v4", 2),
    ];
    let rapier = serde_json::json!({"physics": "rapier"}).as_object().unwrap().clone();
    for (id, measured) in MEASURED {
        let mut counts = single_env_with(id, &rapier);
        assert!(counts.len() >= 5, "{id}: the stretch ended after {} steps", counts.len());
        counts.sort_unstable();
        let median = counts[counts.len() / 2];
        println!(
            "{id} on rapier: {median} allocations per step (median; {} to {})",
            counts[0],
            counts[counts.len() - 1]
        );
        assert!(median <= 2 * measured, "{id} on rapier: {median} allocations per step, measured {measured}");
    }
}
