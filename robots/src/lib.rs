//! `robots`: the MuJoCo locomotion tasks as Gymnasium defines them, on the `sim` crate.
//!
//! Each task file (`hopper.rs`, `ant.rs`, ...) is the task's definition and reads like
//! Gymnasium's env file: its table, the keyword parameters with their defaults per version, and
//! its [`Task`]: observation, reset noise, reward terms and health checks. One env,
//! [`TaskEnv`], steps every task. [`make`] builds an env from its id and keyword parameters
//! (the ids are [`registry::REGISTRY`]'s); the robots' URDFs and sidecars are compiled into the
//! binary ([`assets`]), so nothing is read from disk unless a custom `xml_file` is given.
//!
//! The files, each using only files above it in this list: `env` (the [`Env`] API) and
//! `compare`; `mujoco_env` (the simulation state); `gym` (Gymnasium's shared rules); `kwargs`
//! (the keyword parameters); `assets` (the models); `task` (the [`Task`] trait); `task_env` (the
//! one env over it); `walker` (Hopper's and Walker2d's shared task); the task files; `registry`
//! (the ids and constructors); `vec_env`, `trace` and `render` (the software renderer behind
//! Gymnasium's `render_mode="rgb_array"` and `rl render`).

pub mod ant;
pub mod assets;
pub mod compare;
pub mod env;
pub mod gym;
pub mod half_cheetah;
pub mod hopper;
pub mod humanoid;
pub mod inverted_pendulum;
pub mod kwargs;
pub mod mujoco_env;
pub mod registry;
pub mod render;
pub mod swimmer;
pub mod task;
pub mod task_env;
pub mod trace;
pub mod vec_env;
pub mod walker;
pub mod walker2d;

pub use assets::load_model;
pub use env::{BoxSpace, Env, EnvError, EpisodeState, Info, ObsBlock, RngState, Step, StepOutcome};
pub use gym::Version;
pub use mujoco_env::actuator_space;
pub use registry::{make, make_default, ENV_IDS};
pub use task::Task;
pub use task_env::TaskEnv;
pub use vec_env::{Autoreset, VecEnv, VecEnvBuilder, VecEnvState};
