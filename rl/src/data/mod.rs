//! What the learners learn from: the off-policy replay buffer ([`replay`]; transitions, or
//! windows of them for trust-pcl), the on-policy epoch
//! of fresh experience ([`epoch`]) and the running observation normaliser ([`normalizer`]).

pub mod epoch;
pub mod normalizer;
pub mod replay;

pub use epoch::EpochBatch;
pub use normalizer::{normalize, ObsNormalizer};
pub use replay::{Batch, ReplayBuffer, WindowBatch};
