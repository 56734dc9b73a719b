//! Hostile input (issue 48, item 3): every parser a user can feed gets mutated valid files and
//! random bytes, and must answer Ok or an error value: never a panic, an abort, an allocation
//! sized by a length field the file lies about, or a hang. Parsers: the config TOML, env kwargs
//! JSON, the URDF and its sidecar TOML, trace JSON lines, the plan TOML, the policy and
//! checkpoint safetensors, buffer.bin and state.json.
//!
//! Quick form (CI): `FUZZ_CASES` cases per parser, 300 by default, and `FUZZ_RESUME_CASES` per
//! file of the whole resume, 60 by default. Long form, by hand: `FUZZ_CASES=1000000
//! FUZZ_RESUME_CASES=20000 cargo test --release --test fuzz_parsers -- --test-threads 1`.
//! Each case is bounded in time (`CASE_SECONDS`) and in the bytes it may hold live at once
//! (`PEAK_BYTES`, by the counting allocator below; a request above `REFUSE_BYTES` is refused,
//! which aborts the binary: that is a failure too).

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Live bytes, and the most live at once since the last [`peak_reset`].
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
const REFUSE_BYTES: usize = 1 << 32;
const PEAK_BYTES: usize = 512 << 20;
const CASE_SECONDS: u64 = 10;

struct Counting;

// SAFETY: forwards to the system allocator; only counts.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if l.size() > REFUSE_BYTES {
            return std::ptr::null_mut();
        }
        let live = LIVE.fetch_add(l.size(), Ordering::Relaxed) + l.size();
        PEAK.fetch_max(live, Ordering::Relaxed);
        // SAFETY: the caller's layout contract is passed on unchanged.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        // SAFETY: `p` came from `alloc` with this layout.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

fn cases() -> u32 {
    std::env::var("FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(300)
}

/// Byte strings near `seed`: up to 8 edits, each a flipped byte, a run of random bytes
/// inserted, a range deleted or duplicated, or a number-like token written in.
fn mutated(seed: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    let edit =
        (0u8..5, any::<usize>(), any::<usize>(), proptest::collection::vec(any::<u8>(), 0..16), 0usize..TOKENS.len());
    proptest::collection::vec(edit, 0..8).prop_map(move |edits| {
        let mut b = seed.clone();
        for (kind, at, len, bytes, token) in edits {
            let at = if b.is_empty() { 0 } else { at % b.len() };
            let end = (at + len % 64).min(b.len());
            match kind {
                0 if !b.is_empty() => b[at] ^= 1 << (len % 8),
                1 => {
                    b.splice(at..at, bytes);
                }
                2 => {
                    b.drain(at..end);
                }
                3 => {
                    let dup = b[at..end].to_vec();
                    b.splice(at..at, dup);
                }
                _ => {
                    b.splice(at..end, TOKENS[token].bytes());
                }
            }
        }
        b
    })
}

/// What a hostile file writes where a number or a length stands.
const TOKENS: &[&str] = &[
    "0",
    "-1",
    "1e309",
    "-1e309",
    "nan",
    "inf",
    "18446744073709551615",
    "9223372036854775807",
    "4294967296",
    "1e-320",
    "\"\"",
    "[]",
    "{}",
    "null",
    "true",
    "[[[[[[[[",
    "\"\\u0000\"",
];

/// Inputs for a parser: its valid seed, mutated, or any bytes.
fn inputs(seed: &[u8]) -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![4 => mutated(seed.to_vec()), 1 => proptest::collection::vec(any::<u8>(), 0..2048)]
}

/// Run `parse` on `cases()` inputs from `seed`: each must return (Ok or Err, not panic) within
/// the time and memory bounds. The parser's result is dropped.
fn fuzz<T, E>(name: &str, seed: &[u8], parse: impl Fn(&[u8]) -> Result<T, E>) {
    fuzz_cases(name, seed, cases(), parse)
}

thread_local! {
    /// Set while this thread runs a fuzzed parser: its panics are the test's to report, once.
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// A panic hook that stays silent on fuzzing threads (proptest shrinks a failure through many
/// panicking cases) and prints as usual elsewhere.
fn quiet_panics_while_fuzzing() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                default(info)
            }
        }));
    });
}

fn fuzz_cases<T, E>(name: &str, seed: &[u8], cases: u32, parse: impl Fn(&[u8]) -> Result<T, E>) {
    let describe = |b: &Vec<u8>| format!("{:?} ({} bytes)", String::from_utf8_lossy(b), b.len());
    check_cases(name, inputs(seed), cases, describe, |b| drop(parse(b)));
}

/// Run `case` on `cases` values of `strategy`: each must return (not panic) within the time and
/// memory bounds; a failure names the value as `describe` shows it.
fn check_cases<S: Strategy>(
    name: &str,
    strategy: S,
    cases: u32,
    describe: impl Fn(&S::Value) -> String,
    case: impl Fn(&S::Value),
) {
    quiet_panics_while_fuzzing();
    let mut runner = TestRunner::new(Config { cases, failure_persistence: None, ..Config::default() });
    let outcome = runner.run(&strategy, |value| {
        let (live, start) = (LIVE.load(Ordering::Relaxed), Instant::now());
        PEAK.store(live, Ordering::Relaxed);
        QUIET.with(|q| q.set(true));
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| case(&value)));
        QUIET.with(|q| q.set(false));
        let (took, peak) = (start.elapsed(), PEAK.load(Ordering::Relaxed).saturating_sub(live));
        prop_assert!(caught.is_ok(), "{name}: panicked on {}", describe(&value));
        prop_assert!(took < Duration::from_secs(CASE_SECONDS), "{name}: {took:?} on {}", describe(&value));
        prop_assert!(peak < PEAK_BYTES, "{name}: held {peak} bytes at once for {}", describe(&value));
        Ok(())
    });
    if let Err(e) = outcome {
        panic!("{name}: {e}");
    }
}

fn text(b: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(b)
}

fn fixture(path: &str) -> Vec<u8> {
    std::fs::read(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[test]
fn config_toml() {
    let seed = rl::config::TrainConfig::default_config().to_toml();
    fuzz("config TOML", seed.as_bytes(), |b| rl::config::TrainConfig::from_toml_over_default(&text(b)));
}

#[test]
fn env_kwargs_json() {
    let seed = br#"{"ctrl_cost_weight": 0.001, "frame_skip": 4, "reset_noise_scale": 0.1, "healthy_z_range": [0.7, 1e9], "physics": "rapier", "xml_file": "hopper.urdf"}"#;
    for id in ["Hopper-v5", "Ant-v4", "Humanoid-v5", "Swimmer-v5"] {
        fuzz(&format!("{id} kwargs JSON"), seed, |b| {
            let kwargs: serde_json::Map<String, serde_json::Value> =
                serde_json::from_slice(b).map_err(|e| e.to_string())?;
            let mut env = robots::make(id, &kwargs).map_err(|e| e.to_string())?;
            env.reset(Some(0));
            Ok::<_, String>(())
        });
    }
}

/// Keyword parameters that parse as JSON: real keys (and a few unknown ones) with hostile values.
fn hostile_kwargs() -> impl Strategy<Value = serde_json::Map<String, serde_json::Value>> {
    use serde_json::{json, Value};
    const KEYS: &[&str] = &[
        "ctrl_cost_weight",
        "forward_reward_weight",
        "healthy_reward",
        "terminate_when_unhealthy",
        "healthy_z_range",
        "healthy_state_range",
        "healthy_angle_range",
        "reset_noise_scale",
        "exclude_current_positions_from_observation",
        "frame_skip",
        "xml_file",
        "physics",
        "rapier_substeps",
        "rapier_iterations",
        "rapier_coriolis",
        "rapier_mass_matrix",
        "rapier_damping",
        "rapier_positions",
        "rapier_stepping",
        "rapier_constraints",
        "rapier_limits",
        "rapier_contacts",
        "use_contact_forces",
        "contact_cost_weight",
        "contact_force_range",
        "main_body",
        "include_cfrc_ext_in_observation",
        "render_mode",
        "default_camera_config",
        "max_episode_steps",
        "no_such_key",
    ];
    let value = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(|n| json!(n)),
        any::<u64>().prop_map(|n| json!(n)),
        any::<f64>().prop_map(|x| json!(x)),
        prop::sample::select(vec![
            "inf",
            "-inf",
            "nan",
            "",
            "rapier",
            "mujoco",
            "torso",
            "hopper.urdf",
            "/dev/zero.urdf",
            "/",
            "x.xml",
            "rgb_array",
        ])
        .prop_map(|s| json!(s)),
        proptest::collection::vec(any::<f64>().prop_map(|x| json!(x)), 0..4).prop_map(Value::Array),
        Just(json!({"distance": -1})),
    ];
    proptest::collection::btree_map(prop::sample::select(KEYS), value, 0..6)
        .prop_map(|m| m.into_iter().map(|(k, v)| (k.to_string(), v)).collect())
}

#[test]
fn env_kwargs_structured() {
    for id in robots::ENV_IDS {
        check_cases(
            &format!("{id} kwargs"),
            hostile_kwargs(),
            cases(),
            |k| format!("{k:?}"),
            |kwargs| {
                if let Ok(mut env) = robots::make(id, kwargs) {
                    env.reset(Some(0));
                }
            },
        );
    }
}

#[test]
fn urdf_and_sidecar() {
    let urdf = fixture("assets/urdf/hopper.urdf");
    let sidecar = String::from_utf8(fixture("assets/urdf/hopper.toml")).unwrap();
    fuzz("URDF", &urdf, |b| sim::compile::urdf_str(&text(b), &sidecar, "fuzz.urdf"));
    let urdf = String::from_utf8(urdf).unwrap();
    fuzz("sidecar TOML", sidecar.as_bytes(), |b| sim::compile::urdf_str(&urdf, &text(b), "fuzz.urdf"));
}

#[test]
fn trace_json_lines() {
    use std::io::Read;
    let gz = fixture("tests/data/Hopper-v4.trace.jsonl.gz");
    let mut all = String::new();
    flate2::read::GzDecoder::new(&gz[..]).read_to_string(&mut all).unwrap();
    let seed: String = all.lines().take(4).map(|l| format!("{l}\n")).collect();
    fuzz("trace JSON lines", seed.as_bytes(), |b| robots::trace::Trace::parse("fuzz.jsonl", &text(b)).map(|_| ()));
}

#[test]
fn plan_toml() {
    let seed = fixture("plans/paper-ant-v3.toml");
    let path = std::path::Path::new("fuzz.toml");
    fuzz("plan TOML", &seed, |b| rl::sweep::Plan::parse(&text(b), path));
}

#[test]
fn policy_safetensors() {
    let seed = fixture("rl/tests/data/checkpoints/otr-v1/policy.safetensors");
    fuzz("policy safetensors", &seed, rl::format::ExportedPolicy::from_bytes);
}

#[test]
fn checkpoint_safetensors_and_buffer() {
    let ckpt = "rl/tests/data/checkpoints/otr-v1/checkpoint";
    let seed = fixture(&format!("{ckpt}/learner.safetensors"));
    fuzz("learner.safetensors", &seed, rl::format::TensorStore::from_bytes);
    let seed = fixture(&format!("{ckpt}/buffer.bin"));
    fuzz("buffer.bin", &seed, rl::data::ReplayBuffer::from_bytes);
}

#[test]
fn state_json() {
    let run = "rl/tests/data/checkpoints/otr-v1";
    let cfg = rl::config::TrainConfig::from_toml_over_default(
        &String::from_utf8(fixture(&format!("{run}/config.toml"))).unwrap(),
    )
    .unwrap();
    let seed = fixture(&format!("{run}/checkpoint/state.json"));
    let path = std::path::Path::new("state.json");
    fuzz("state.json", &seed, |b| rl::run::state::RunState::parse(&text(b), path, &mut cfg.clone()).map(|_| ()));
}

/// A resume from the committed checkpoint with one of its files replaced by a hostile one: an
/// error naming the file, never a panic; what reads every file (state.json's env and generator
/// states included) is exercised, not only each parser.
#[test]
fn resume_from_hostile_checkpoint_files() {
    let from = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rl/tests/data/checkpoints/otr-v1");
    let dir = std::env::temp_dir().join(format!("fuzz-resume-{}", std::process::id()));
    for name in ["state.json", "buffer.bin", "learner.safetensors"] {
        let _ = std::fs::remove_dir_all(&dir);
        for sub in ["", "checkpoint"] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
            for e in std::fs::read_dir(from.join(sub)).unwrap().map(Result::unwrap) {
                if e.file_type().unwrap().is_file() {
                    std::fs::copy(e.path(), dir.join(sub).join(e.file_name())).unwrap();
                }
            }
        }
        let target = dir.join("checkpoint").join(name);
        let seed = std::fs::read(&target).unwrap();
        // A resume builds envs and a learner (~5 ms): its own, smaller count.
        let n = std::env::var("FUZZ_RESUME_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(60);
        fuzz_cases(&format!("resume with a hostile {name}"), &seed, n, |b| {
            std::fs::write(&target, b).unwrap();
            rl::run::Trainer::resume(&dir, None).map(|_| ())
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
}
