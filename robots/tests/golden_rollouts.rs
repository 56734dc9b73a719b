//! Golden rollouts: every registered id (and a few keyword variants, and the rapier engine)
//! reset with seed 7 and stepped with 300 seeded pseudo-random actions inside the action space,
//! resetting whenever an episode ends. Everything the env returns is folded into one FNV-1a hash
//! per case over the bits of the numbers: the reset and step observations, rewards,
//! terminated/truncated flags, every info key and value and the instability flag, and besides
//! those the spaces, `dt`, the observation blocks and flags, `evaluate` of every step's start
//! state, and the episode state at the end.
//!
//! The constants in [`GOLDEN`] were produced by the code before the Task refactor (issue 46),
//! at commit 8f40693 (`cargo test --release -p robots --test golden_rollouts -- --nocapture`
//! prints them). A change that alters any of these numbers by one bit fails here; one that means
//! to change behaviour regenerates them and says why in its commit. The rapier cases were
//! regenerated once since: a reset now returns the rapier world to the one built (issue 47's
//! check_env found that an episode from a seed depended on the episodes before it, through
//! rapier's contact warm start); their first episodes are unchanged. With vendor patch 0001 the
//! rapier engine integrates the velocity-product forces explicitly by default (issue 44): the
//! cases with `"rapier_coriolis": "implicit"` are the earlier rapier hashes, unchanged (the
//! patch leaves rapier's own integration bit for bit), and the default's were generated then.
//! With patch 0002 (trapezoid positions) the robots got their own rapier substeps and position
//! integration (their sidecars' `[rapier]` tables): the upstream cases now say their substeps
//! and Euler positions and keep their hashes; the defaults' were generated then (HalfCheetah's
//! and InvertedPendulum's kept theirs where their settings did not change). With patch 0003 the engine makes MuJoCo's
//! joint-limit rows by default: the upstream cases say `"rapier_limits": "soft"` and keep their
//! hashes; the defaults' were generated then. With patch 0004 the engine makes MuJoCo's contact
//! rows and the robots have their own sweeps per substep by default: the upstream cases say
//! `"rapier_contacts": "soft", "rapier_iterations": 1` and keep their hashes; the defaults' were
//! generated then, and again when a pair's contact margin became the sum of its geoms' (as
//! MuJoCo's) and a set state began to build the rapier world again (Hopper, Ant, Humanoid), and
//! when the pyramid took MuJoCo's contact frame along a capsule's axis. On the MuJoCo engine,
//! Humanoid's cases were regenerated when its solver became MuJoCo's PGS, warm-started (before:
//! the exact minimiser), and those of Humanoid and Hopper with long contact episodes when the
//! contacts took MuJoCo's order (body pairs by id): the exact solve's sums round differently;
//! then Ant's and Humanoid's when RK4 turned their free joint's orientation as MuJoCo 4.0.1 does
//! (Runge-Kutta-Munthe-Kaas), and Humanoid's when PGS's stopping test took the mass matrix's
//! diagonal at the state (as 4.0.1) and the contacts within a body pair took MuJoCo's midphase
//! order. With patch 0005 the rapier engine assembles and factors the mass matrix along the tree
//! by default (the same matrix to round-off, summed in another order): the defaults' rapier
//! hashes were generated then, and two cases with `"rapier_mass_matrix": "dense"` keep the
//! earlier defaults' hashes (the dense path is unchanged bit for bit). With patch 0007 the
//! damping of MuJoCo's Euler models acts after the constraints and HalfCheetah sweeps 100 times
//! per substep: its defaults' rapier hashes were generated then, and a case with
//! `"rapier_damping": "implicit", "rapier_iterations": 10` keeps the earlier default's. With
//! RK4 stepping (`sim/src/rapier/rk4.rs`, vendor patch 0008) the sidecars of Walker2d, Swimmer,
//! InvertedPendulum, Ant and Humanoid take `stepping = "rk4"`: their defaults' rapier hashes
//! were generated then; the upstream cases say `"rapier_stepping": "substeps"`, three cases
//! (`SUBSTEPPED`) and Humanoid's dense one give the earlier defaults' substeps and sweeps, and
//! all of them keep their hashes (a set state now also moves the colliders, which changed no
//! hash: the engine builds its world anew at a set state). Ant's and Humanoid's were generated
//! again when an RK4 step's first stage began from the world as it stands instead of writing the
//! same state into it again (the free root's conversion in and out rounds in the last bit).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// FNV-1a, 64-bit, over bytes: stable across platforms and Rust versions.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn u64(&mut self, x: u64) {
        self.bytes(&x.to_le_bytes());
    }
    fn f64(&mut self, x: f64) {
        self.u64(x.to_bits());
    }
    fn f64s(&mut self, xs: &[f64]) {
        self.u64(xs.len() as u64);
        xs.iter().for_each(|&x| self.f64(x));
    }
    fn bool(&mut self, b: bool) {
        self.bytes(&[u8::from(b)]);
    }
    fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.bytes(s.as_bytes());
    }
    fn info(&mut self, info: &robots::Info) {
        self.u64(info.values.len() as u64);
        for (k, v) in info.values.iter() {
            self.str(k);
            self.f64(v);
        }
        self.bool(info.unstable);
    }
}

const STEPS: usize = 300;
const SEED: u64 = 7;
const ACTION_SEED: u64 = 0x5eed_0046;

/// The hash of one case's rollout.
fn rollout_hash(id: &str, kwargs: &str) -> u64 {
    let kw: serde_json::Map<String, serde_json::Value> = serde_json::from_str(kwargs).unwrap();
    let mut env = robots::make(id, &kw).unwrap_or_else(|e| panic!("{id} {kwargs}: {e}"));
    let mut h = Fnv::new();
    h.str(env.id());
    let (os, asp) = (env.observation_space(), env.action_space());
    h.f64s(&os.low);
    h.f64s(&os.high);
    h.f64s(&asp.low);
    h.f64s(&asp.high);
    h.f64(env.dt());
    h.u64(env.max_episode_steps() as u64);
    for b in env.obs_blocks() {
        h.str(b.name);
        h.u64(b.len as u64);
        h.bool(b.state_function);
    }
    h.bool(env.obs_is_state_function());
    h.bool(env.reward_is_state_function());

    let mut rng = ChaCha8Rng::seed_from_u64(ACTION_SEED);
    let (obs, info) = env.reset(Some(SEED));
    h.f64s(&obs);
    h.info(&info);
    let bound = |x: f64, default: f64| if x.is_finite() { x } else { default };
    for _ in 0..STEPS {
        let action: Vec<f64> = asp
            .low
            .iter()
            .zip(&asp.high)
            .map(|(&lo, &hi)| {
                let (lo, hi) = (bound(lo, -1.0), bound(hi, 1.0));
                lo + rng.random::<f64>() * (hi - lo)
            })
            .collect();
        let prev_qpos = env.data().qpos.clone();
        let s = env.step(&action).unwrap();
        h.f64s(&s.obs);
        h.f64(s.reward);
        h.bool(s.terminated);
        h.bool(s.truncated);
        h.info(&s.info);
        h.f64s(&env.data().qpos);
        h.f64s(&env.data().qvel);
        h.u64(env.elapsed_steps() as u64);
        let (r, t, i) = env.evaluate(&prev_qpos, &action);
        h.f64(r);
        h.bool(t);
        h.info(&i);
        if s.terminated || s.truncated {
            let (obs, info) = env.reset(None);
            h.f64s(&obs);
            h.info(&info);
        }
    }
    let st = env.episode_state();
    h.f64s(&st.qpos);
    h.f64s(&st.qvel);
    h.u64(st.elapsed_steps as u64);
    h.bytes(&st.rng.seed);
    h.u64(st.rng.stream);
    h.str(&st.rng.word_pos);
    h.f64s(&st.xpos);
    h.f64s(&st.xipos);
    h.0
}

/// (id, kwargs as JSON, hash) of every case. Every id in `robots::ENV_IDS` has its default case
/// here (checked by [`every_id_has_a_golden_case`]).
const GOLDEN: &[(&str, &str, u64)] = &[
    ("Hopper-v4", r#"{}"#, 0x41af06644247ccdf),
    ("Hopper-v5", r#"{}"#, 0x6ad5508ed7301b69),
    ("Walker2d-v4", r#"{}"#, 0x05ebf0f5334febe8),
    ("Walker2d-v5", r#"{}"#, 0x8a5f6f7a02a6bdcd),
    ("InvertedPendulum-v4", r#"{}"#, 0x30591b18ffaeafaa),
    ("InvertedPendulum-v5", r#"{}"#, 0xd3d2a47ed4c1d689),
    ("Swimmer-v4", r#"{}"#, 0x9a3c0e13549a71c9),
    ("Swimmer-v5", r#"{}"#, 0x6621daafb1f6d141),
    ("HalfCheetah-v4", r#"{}"#, 0x5cf237134210415d),
    ("HalfCheetah-v5", r#"{}"#, 0x9062cd5c9ca9dd07),
    ("Ant-v4", r#"{}"#, 0x990f03fa1dfa243f),
    ("Ant-v5", r#"{}"#, 0x44121c84c1cee703),
    ("Humanoid-v4", r#"{}"#, 0xdd4171cebe4a8d96),
    ("Humanoid-v5", r#"{}"#, 0x01985b69cc08ee28),
    (
        "Hopper-v4",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0xbf52d535b41c5d29,
    ),
    (
        "Hopper-v5",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0x179387992de15c89,
    ),
    (
        "Walker2d-v4",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0xfcaaf1719cd56aa2,
    ),
    (
        "Walker2d-v5",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0x32fe3937ba7e6688,
    ),
    (
        "InvertedPendulum-v4",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0x46a78798305d135c,
    ),
    (
        "InvertedPendulum-v5",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0x11c6155a05edda63,
    ),
    (
        "Swimmer-v4",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0xe089ec02bb49ddb9,
    ),
    (
        "Swimmer-v5",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0x8c558999cea23d2f,
    ),
    (
        "HalfCheetah-v4",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_substeps": 1, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0xd1cc618cff799190,
    ),
    (
        "HalfCheetah-v5",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_substeps": 1, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0x2e1f66c5eb64b5ee,
    ),
    (
        "Ant-v4",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0xc228920d82553bce,
    ),
    (
        "Ant-v5",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0x91c1bf09daf1ecc7,
    ),
    (
        "Humanoid-v4",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0x92670dfcf5be10fd,
    ),
    (
        "Humanoid-v5",
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#,
        0xc9d276ab53f5d9a8,
    ),
    ("Hopper-v4", r#"{"physics": "rapier"}"#, 0xfe19836c81952b6f),
    ("Hopper-v5", r#"{"physics": "rapier"}"#, 0xbc1c3df49e15970d),
    ("Walker2d-v4", r#"{"physics": "rapier"}"#, 0xb62f867c190e7351),
    ("Walker2d-v5", r#"{"physics": "rapier"}"#, 0x6f8bd4472add5252),
    ("InvertedPendulum-v4", r#"{"physics": "rapier"}"#, 0xb6ba1e704a38a47b),
    ("InvertedPendulum-v5", r#"{"physics": "rapier"}"#, 0x030d4e1301e1b610),
    ("Swimmer-v4", r#"{"physics": "rapier"}"#, 0x506b9d5ca515b265),
    ("Swimmer-v5", r#"{"physics": "rapier"}"#, 0x8144514a0ffa3b1d),
    ("HalfCheetah-v4", r#"{"physics": "rapier"}"#, 0x16b3d5ea600449ff),
    ("HalfCheetah-v5", r#"{"physics": "rapier"}"#, 0x212ee349c4df7c65),
    ("Ant-v4", r#"{"physics": "rapier"}"#, 0x91ce2b0588bd5001),
    ("Ant-v5", r#"{"physics": "rapier"}"#, 0x4af59561c14ba83b),
    ("Humanoid-v4", r#"{"physics": "rapier"}"#, 0xfdcffd6349b0bd94),
    ("Humanoid-v5", r#"{"physics": "rapier"}"#, 0x86d09c2a836f3de9),
    ("Hopper-v4", r#"{"physics": "rapier", "rapier_mass_matrix": "dense"}"#, 0xbb0114bbcdd80db5),
    (
        "Humanoid-v4",
        r#"{"physics": "rapier", "rapier_mass_matrix": "dense", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_iterations": 30, "rapier_positions": "trapezoid"}"#,
        0x109ae8e3aed2f988,
    ),
    (
        "HalfCheetah-v4",
        r#"{"physics": "rapier", "rapier_damping": "implicit", "rapier_iterations": 10}"#,
        0x67f5dfddb0f9b87e,
    ),
    (
        "Walker2d-v4",
        r#"{"physics": "rapier", "rapier_stepping": "substeps", "rapier_substeps": 2, "rapier_iterations": 10, "rapier_positions": "trapezoid"}"#,
        0x78e5bb14c8ec00b8,
    ),
    (
        "Ant-v4",
        r#"{"physics": "rapier", "rapier_stepping": "substeps", "rapier_substeps": 8, "rapier_iterations": 1, "rapier_positions": "trapezoid"}"#,
        0xcdfd691cad602e2c,
    ),
    (
        "Humanoid-v4",
        r#"{"physics": "rapier", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_iterations": 30, "rapier_positions": "trapezoid"}"#,
        0xfd7e5fdd0387d1e3,
    ),
    ("Ant-v4", r#"{"use_contact_forces": true}"#, 0xc32fc389a33ea7cd),
    ("Humanoid-v4", r#"{"contact_cost_weight": 5e-7}"#, 0x729e176a4744734d),
    ("Hopper-v4", r#"{"terminate_when_unhealthy": false}"#, 0xd35e3554e489e6fa),
    (
        "Hopper-v5",
        r#"{"exclude_current_positions_from_observation": false, "terminate_when_unhealthy": false}"#,
        0x76129c8235ec172a,
    ),
    ("Walker2d-v5", r#"{"xml_file": "walker2d.xml", "frame_skip": 3}"#, 0xff6047f6851996bb),
    ("Swimmer-v5", r#"{"exclude_current_positions_from_observation": false}"#, 0x3c4581d6a7e0134b),
    ("HalfCheetah-v5", r#"{"exclude_current_positions_from_observation": false}"#, 0xee1b29559a855137),
    ("InvertedPendulum-v5", r#"{"reset_noise_scale": 0.1}"#, 0xfa44ab6125a2d527),
    ("Ant-v5", r#"{"include_cfrc_ext_in_observation": false, "main_body": "torso"}"#, 0xfe4acf9cfe8bc2b8),
    (
        "Humanoid-v5",
        r#"{"include_cinert_in_observation": false, "include_cvel_in_observation": false}"#,
        0x3ff0f36a2a1b1804,
    ),
];

#[test]
fn every_id_has_a_golden_case() {
    for id in robots::ENV_IDS {
        assert!(GOLDEN.iter().any(|(i, k, _)| i == id && *k == "{}"), "{id} has no default golden case");
    }
}

#[test]
fn rollouts_match_their_golden_hashes() {
    let mut wrong = Vec::new();
    for &(id, kwargs, want) in GOLDEN {
        let got = rollout_hash(id, kwargs);
        println!("    (\"{id}\", r#\"{kwargs}\"#, 0x{got:016x}),");
        if got != want {
            wrong.push(format!("{id} {kwargs}: 0x{got:016x}, golden 0x{want:016x}"));
        }
    }
    assert!(wrong.is_empty(), "rollouts differ from their golden hashes:\n{}", wrong.join("\n"));
}

/// Prints the hashes of every case (for regenerating [`GOLDEN`]): `-- --ignored --nocapture`.
#[test]
#[ignore]
fn print_golden_hashes() {
    for (id, kwargs) in cases() {
        println!("    (\"{id}\", r#\"{kwargs}\"#, 0x{:016x}),", rollout_hash(id, kwargs));
    }
}

/// The RK4 robots' earlier rapier defaults, before their sidecars took `stepping = "rk4"`:
/// rapier's substeps with the trapezoid rule, at the substeps and sweeps they had.
const SUBSTEPPED: [(&str, &str); 3] = [
    (
        "Walker2d-v4",
        r#"{"physics": "rapier", "rapier_stepping": "substeps", "rapier_substeps": 2, "rapier_iterations": 10, "rapier_positions": "trapezoid"}"#,
    ),
    (
        "Ant-v4",
        r#"{"physics": "rapier", "rapier_stepping": "substeps", "rapier_substeps": 8, "rapier_iterations": 1, "rapier_positions": "trapezoid"}"#,
    ),
    (
        "Humanoid-v4",
        r#"{"physics": "rapier", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_iterations": 30, "rapier_positions": "trapezoid"}"#,
    ),
];

/// rapier's own integration, unpatched in effect (vendor patches 0001-0004 switched off): the
/// semi-implicit velocity-product forces, Euler positions, rapier's soft limit rows and its
/// contact constraints with one sweep per substep, with the
/// substeps the engine took by default before the robots had their own (16 for RK4, 1 for
/// MuJoCo's Euler).
fn upstream_rapier(id: &str) -> &'static str {
    if id.starts_with("HalfCheetah") {
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_substeps": 1, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#
    } else {
        r#"{"physics": "rapier", "rapier_coriolis": "implicit", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_positions": "euler", "rapier_limits": "soft", "rapier_contacts": "soft", "rapier_iterations": 1}"#
    }
}

/// The cases [`GOLDEN`] covers: every id by default and on rapier, and the keyword variants.
fn cases() -> Vec<(&'static str, &'static str)> {
    let mut c: Vec<(&str, &str)> = robots::ENV_IDS.iter().map(|&id| (id, "{}")).collect();
    c.extend(robots::ENV_IDS.iter().map(|&id| (id, upstream_rapier(id))));
    c.extend(robots::ENV_IDS.iter().map(|&id| (id, r#"{"physics": "rapier"}"#)));
    c.push(("Hopper-v4", r#"{"physics": "rapier", "rapier_mass_matrix": "dense"}"#));
    c.push((
        "Humanoid-v4",
        r#"{"physics": "rapier", "rapier_mass_matrix": "dense", "rapier_stepping": "substeps", "rapier_substeps": 16, "rapier_iterations": 30, "rapier_positions": "trapezoid"}"#,
    ));
    c.push(("HalfCheetah-v4", r#"{"physics": "rapier", "rapier_damping": "implicit", "rapier_iterations": 10}"#));
    for (id, kwargs) in SUBSTEPPED {
        c.push((id, kwargs));
    }
    c.push(("Ant-v4", r#"{"use_contact_forces": true}"#));
    c.push(("Humanoid-v4", r#"{"contact_cost_weight": 5e-7}"#));
    c.push(("Hopper-v4", r#"{"terminate_when_unhealthy": false}"#));
    c.push((
        "Hopper-v5",
        r#"{"exclude_current_positions_from_observation": false, "terminate_when_unhealthy": false}"#,
    ));
    c.push(("Walker2d-v5", r#"{"xml_file": "walker2d.xml", "frame_skip": 3}"#));
    c.push(("Swimmer-v5", r#"{"exclude_current_positions_from_observation": false}"#));
    c.push(("HalfCheetah-v5", r#"{"exclude_current_positions_from_observation": false}"#));
    c.push(("InvertedPendulum-v5", r#"{"reset_noise_scale": 0.1}"#));
    c.push(("Ant-v5", r#"{"include_cfrc_ext_in_observation": false, "main_body": "torso"}"#));
    c.push(("Humanoid-v5", r#"{"include_cinert_in_observation": false, "include_cvel_in_observation": false}"#));
    c
}
