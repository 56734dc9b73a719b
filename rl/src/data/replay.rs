//! The replay buffer: capacity 10^6 transitions, stored compactly.
//!
//! Observations are stored once, as f32: a transition's next observation is the observation of
//! the following transition of the same env instance, so the buffer keeps one ring per instance
//! of the vectorised env. Only where an episode ended (the next stored observation belongs to a
//! new episode) is the final observation kept separately, in a side table. Bytes per transition:
//! 4 * (obs_dim + act_dim) + 4 (reward) + 1 (flags), plus the side table's share (see
//! [`ReplayBuffer::bytes_per_transition`]); Humanoid's 10^6 transitions take about 1.6 GB.
//!
//! Non-finite values are refused with an error: a NaN never enters the buffer silently.

use rand::Rng;
use std::collections::HashMap;

const TERMINATED: u8 = 1;
const ENDED: u8 = 2;

/// One sampled minibatch, row-major.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// 1.0 where the episode terminated (no bootstrap), else 0.0 (truncation still bootstraps).
    pub done: Vec<f32>,
}

impl Batch {
    pub fn new(batch: usize, obs_dim: usize, act_dim: usize) -> Self {
        Batch {
            obs: vec![0.0; batch * obs_dim],
            act: vec![0.0; batch * act_dim],
            rew: vec![0.0; batch],
            next_obs: vec![0.0; batch * obs_dim],
            done: vec![0.0; batch],
        }
    }
}

/// A minibatch of sub-trajectories (Trust-PCL's windows): `n` windows of up to `d` consecutive
/// transitions of one env instance, `d` rows per window (rows past a window's length are zero).
#[derive(Debug, Clone, Default)]
pub struct WindowBatch {
    pub n: usize,
    pub d: usize,
    /// `[n * d, obs_dim]`, `[n * d, act_dim]`, `[n * d]`.
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    /// Transitions in each window (1..=d): fewer where its episode ended or the stream's newest
    /// transition came first.
    pub len: Vec<usize>,
    /// The observation after each window's last transition, `[n, obs_dim]`.
    pub last_obs: Vec<f32>,
    /// 0.0 where the window's last transition terminated its episode (no bootstrap), else 1.0.
    pub live: Vec<f32>,
}

impl WindowBatch {
    pub fn new(n: usize, d: usize, obs_dim: usize, act_dim: usize) -> Self {
        WindowBatch {
            n,
            d,
            obs: vec![0.0; n * d * obs_dim],
            act: vec![0.0; n * d * act_dim],
            rew: vec![0.0; n * d],
            len: vec![0; n],
            last_obs: vec![0.0; n * obs_dim],
            live: vec![0.0; n],
        }
    }
}

/// Why a transition was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BufferError {
    #[error("transition from env {env} has a non-finite {field}")]
    NotFinite { env: usize, field: &'static str },
    #[error("transition has {got} {field} values, expected {want}")]
    Length { field: &'static str, got: usize, want: usize },
}

/// One env instance's ring of transitions.
#[derive(Debug, Clone)]
struct Ring {
    obs: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    flags: Vec<u8>,
    /// Next observation of the newest transition (not yet followed by another).
    pending_next: Vec<f32>,
    /// Final observations of transitions that ended an episode, by slot.
    finals: HashMap<u32, Vec<f32>>,
    /// Next slot to write and number of valid slots.
    head: usize,
    len: usize,
}

/// A compact replay buffer over K env instances.
#[derive(Debug, Clone)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    per_ring: usize,
    rings: Vec<Ring>,
}

impl ReplayBuffer {
    /// `capacity` transitions in total, split evenly over `num_envs` rings.
    pub fn new(capacity: usize, num_envs: usize, obs_dim: usize, act_dim: usize) -> Self {
        assert!(capacity >= num_envs && num_envs > 0);
        let per_ring = capacity / num_envs;
        let ring = || Ring {
            obs: Vec::new(),
            act: Vec::new(),
            rew: Vec::new(),
            flags: Vec::new(),
            pending_next: vec![0.0; obs_dim],
            finals: HashMap::new(),
            head: 0,
            len: 0,
        };
        ReplayBuffer { obs_dim, act_dim, per_ring, rings: (0..num_envs).map(|_| ring()).collect() }
    }

    pub fn len(&self) -> usize {
        self.rings.iter().map(|r| r.len).sum()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn capacity(&self) -> usize {
        self.per_ring * self.rings.len()
    }

    /// Measured storage per stored transition, side table included.
    pub fn bytes_per_transition(&self) -> f64 {
        let base = 4 * (self.obs_dim + self.act_dim) + 4 + 1;
        let n = self.len().max(1);
        let finals: usize = self.rings.iter().map(|r| r.finals.len()).sum();
        base as f64 + (finals * (4 * self.obs_dim + 16)) as f64 / n as f64
    }

    /// Add env `env`'s transition (obs, act, rew, next_obs); `terminated` ends the episode without
    /// bootstrap, `ended` (terminated or truncated) says the next stored obs starts a new episode.
    #[allow(clippy::too_many_arguments)]
    pub fn add(
        &mut self,
        env: usize,
        obs: &[f64],
        act: &[f64],
        rew: f64,
        next_obs: &[f64],
        terminated: bool,
        ended: bool,
    ) -> Result<(), BufferError> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        for (field, v, want) in [("obs", obs, od), ("action", act, ad), ("next_obs", next_obs, od)] {
            if v.len() != want {
                return Err(BufferError::Length { field, got: v.len(), want });
            }
            if v.iter().any(|x| !x.is_finite() || x.abs() > f32::MAX as f64) {
                return Err(BufferError::NotFinite { env, field });
            }
        }
        if !rew.is_finite() {
            return Err(BufferError::NotFinite { env, field: "reward" });
        }
        let per_ring = self.per_ring;
        let r = &mut self.rings[env];
        let slot = r.head;
        if r.obs.len() < per_ring * od {
            // Grow lazily up to capacity (memory is committed as transitions arrive).
            r.obs.resize((slot + 1) * od, 0.0);
            r.act.resize((slot + 1) * ad, 0.0);
            r.rew.resize(slot + 1, 0.0);
            r.flags.resize(slot + 1, 0);
        }
        // The previous transition's next obs is this obs unless its episode ended.
        r.finals.remove(&(slot as u32));
        for (k, &x) in obs.iter().enumerate() {
            r.obs[slot * od + k] = x as f32;
        }
        for (k, &x) in act.iter().enumerate() {
            r.act[slot * ad + k] = x as f32;
        }
        r.rew[slot] = rew as f32;
        r.flags[slot] = (if terminated { TERMINATED } else { 0 }) | (if ended { ENDED } else { 0 });
        if ended {
            r.finals.insert(slot as u32, next_obs.iter().map(|&x| x as f32).collect());
        }
        for (k, &x) in next_obs.iter().enumerate() {
            r.pending_next[k] = x as f32;
        }
        r.head = (slot + 1) % per_ring;
        r.len = (r.len + 1).min(per_ring);
        Ok(())
    }

    /// End env `env`'s stream at its newest transition without terminating it: the transition
    /// that would have followed was kept out (an exploded simulation), so the newest one's next
    /// observation is its own, not the next stored one.
    pub fn cut(&mut self, env: usize) {
        let per_ring = self.per_ring;
        let r = &mut self.rings[env];
        if r.len == 0 {
            return;
        }
        let newest = (r.head + per_ring - 1) % per_ring;
        if r.flags[newest] & ENDED == 0 {
            r.flags[newest] |= ENDED;
            r.finals.insert(newest as u32, r.pending_next.clone());
        }
    }

    /// Fill `out` with `out.n` windows of up to `out.d` consecutive transitions, sampled with
    /// replacement with weight exp(-decay * age) for a start `age` transitions older than its
    /// stream's newest (decay 0: uniform). A window ends early at its episode's end or at the
    /// newest transition and bootstraps from the observation after its last transition.
    pub fn sample_windows(&self, rng: &mut impl Rng, decay: f64, out: &mut WindowBatch) {
        let (od, ad, d, per_ring) = (self.obs_dim, self.act_dim, out.d, self.per_ring);
        assert!(!self.is_empty(), "sampling from an empty buffer");
        // A stream of `len` holds total weight sum_{a < len} exp(-decay a).
        let weight = |len: usize| {
            if decay > 0.0 {
                (1.0 - (-decay * len as f64).exp()) / (1.0 - (-decay).exp())
            } else {
                len as f64
            }
        };
        let total: f64 = self.rings.iter().map(|r| weight(r.len)).sum();
        out.obs.fill(0.0);
        out.act.fill(0.0);
        out.rew.fill(0.0);
        for w in 0..out.n {
            let mut u = rng.random::<f64>() * total;
            let mut e = 0;
            while e + 1 < self.rings.len() && (u >= weight(self.rings[e].len) || self.rings[e].len == 0) {
                u -= weight(self.rings[e].len);
                e += 1;
            }
            let r = &self.rings[e];
            // The age by inversion of the truncated geometric distribution.
            let v: f64 = rng.random();
            let age = if decay > 0.0 {
                (-(1.0 - v * (1.0 - (-decay * r.len as f64).exp())).ln() / decay) as usize
            } else {
                (v * r.len as f64) as usize
            }
            .min(r.len - 1);
            let newest = (r.head + per_ring - 1) % per_ring;
            let mut slot = (newest + per_ring - age) % per_ring;
            let last = &mut out.last_obs[w * od..(w + 1) * od];
            for i in 0..d {
                let row = w * d + i;
                out.obs[row * od..(row + 1) * od].copy_from_slice(&r.obs[slot * od..(slot + 1) * od]);
                out.act[row * ad..(row + 1) * ad].copy_from_slice(&r.act[slot * ad..(slot + 1) * ad]);
                out.rew[row] = r.rew[slot];
                out.len[w] = i + 1;
                out.live[w] = 1.0;
                let next = (slot + 1) % per_ring;
                if r.flags[slot] & ENDED != 0 {
                    last.copy_from_slice(&r.finals[&(slot as u32)]);
                    out.live[w] = if r.flags[slot] & TERMINATED != 0 { 0.0 } else { 1.0 };
                    break;
                } else if slot == newest {
                    last.copy_from_slice(&r.pending_next);
                    break;
                } else if i + 1 == d {
                    last.copy_from_slice(&r.obs[next * od..(next + 1) * od]);
                }
                slot = next;
            }
        }
    }

    /// Fill `out` with `n` transitions sampled uniformly (with replacement).
    pub fn sample(&self, rng: &mut impl Rng, n: usize, out: &mut Batch) {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let total = self.len();
        assert!(total > 0, "sampling from an empty buffer");
        for b in 0..n {
            // Uniform over all stored transitions: pick a global index and locate its ring.
            let mut i = rng.random_range(0..total);
            let mut e = 0;
            while i >= self.rings[e].len {
                i -= self.rings[e].len;
                e += 1;
            }
            let r = &self.rings[e];
            // Oldest valid slot first when the ring has wrapped.
            let slot = if r.len == self.per_ring { (r.head + i) % self.per_ring } else { i };
            out.obs[b * od..(b + 1) * od].copy_from_slice(&r.obs[slot * od..(slot + 1) * od]);
            out.act[b * ad..(b + 1) * ad].copy_from_slice(&r.act[slot * ad..(slot + 1) * ad]);
            out.rew[b] = r.rew[slot];
            out.done[b] = if r.flags[slot] & TERMINATED != 0 { 1.0 } else { 0.0 };
            let next = (slot + 1) % self.per_ring;
            let newest = next == r.head;
            let dst = &mut out.next_obs[b * od..(b + 1) * od];
            if r.flags[slot] & ENDED != 0 {
                dst.copy_from_slice(&r.finals[&(slot as u32)]);
            } else if newest {
                dst.copy_from_slice(&r.pending_next);
            } else {
                dst.copy_from_slice(&r.obs[next * od..(next + 1) * od]);
            }
        }
    }

    /// Serialise to bytes (for checkpoints): dims, rings, side tables.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        let put = |out: &mut Vec<u8>, x: u64| out.extend_from_slice(&x.to_le_bytes());
        put(&mut out, self.obs_dim as u64);
        put(&mut out, self.act_dim as u64);
        put(&mut out, self.per_ring as u64);
        put(&mut out, self.rings.len() as u64);
        for r in &self.rings {
            put(&mut out, r.head as u64);
            put(&mut out, r.len as u64);
            put(&mut out, r.rew.len() as u64);
            for v in [&r.obs, &r.act, &r.rew, &r.pending_next] {
                for x in v.iter() {
                    out.extend_from_slice(&x.to_le_bytes());
                }
            }
            out.extend_from_slice(&r.flags);
            let mut keys: Vec<&u32> = r.finals.keys().collect();
            keys.sort();
            put(&mut out, keys.len() as u64);
            for k in keys {
                put(&mut out, *k as u64);
                for x in &r.finals[k] {
                    out.extend_from_slice(&x.to_le_bytes());
                }
            }
        }
        out
    }

    /// Inverse of [`ReplayBuffer::to_bytes`]. Every count is checked against the bytes that
    /// remain before anything is allocated for it, and the rings' positions against their
    /// sizes, so a damaged or hostile file is an error, never a panic or a huge allocation.
    pub fn from_bytes(b: &[u8]) -> Result<Self, String> {
        let mut c = Cursor { b, pos: 0 };
        let (od, ad, per_ring, nr) = (c.u64()?, c.u64()?, c.u64()?, c.u64()?);
        // A ring is at least its three counts, its pending next observation and its finals' count.
        let ring_min = od.checked_mul(4).and_then(|n| n.checked_add(4 * 8)).ok_or("replay buffer obs_dim too large")?;
        if nr > c.remaining() / ring_min {
            return Err(format!(
                "replay buffer claims {nr} rings, the data holds at most {}",
                c.remaining() / ring_min
            ));
        }
        let mut rings = Vec::with_capacity(nr);
        for i in 0..nr {
            let (head, len, stored) = (c.u64()?, c.u64()?, c.u64()?);
            if stored > per_ring || len > stored || head > stored || (head == per_ring && per_ring > 0) {
                return Err(format!(
                    "replay buffer ring {i}: head {head}, len {len}, stored {stored} do not fit {per_ring} slots"
                ));
            }
            let obs = c.f32s(stored.checked_mul(od).ok_or("replay buffer size overflows")?)?;
            let act = c.f32s(stored.checked_mul(ad).ok_or("replay buffer size overflows")?)?;
            let rew = c.f32s(stored)?;
            let pending_next = c.f32s(od)?;
            let flags = c.take(stored)?.to_vec();
            let nf = c.u64()?;
            let mut finals = HashMap::new();
            for _ in 0..nf {
                let k = c.u64()?;
                if k >= stored {
                    return Err(format!("replay buffer ring {i}: a final observation for slot {k} of {stored}"));
                }
                finals.insert(k as u32, c.f32s(od)?);
            }
            rings.push(Ring { obs, act, rew, flags, pending_next, finals, head, len });
        }
        if c.pos != b.len() {
            return Err("replay buffer data has trailing bytes".into());
        }
        Ok(ReplayBuffer { obs_dim: od, act_dim: ad, per_ring, rings })
    }

    /// (env instances, obs_dim, act_dim, slots per instance): what a checkpoint's buffer must
    /// share with the run that resumes it.
    pub fn shape(&self) -> (usize, usize, usize, usize) {
        (self.rings.len(), self.obs_dim, self.act_dim, self.per_ring)
    }
}

/// Little-endian reader over checkpoint bytes.
struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).ok_or("replay buffer data truncated")?;
        let s = self.b.get(self.pos..end).ok_or("replay buffer data truncated")?;
        self.pos = end;
        Ok(s)
    }
    fn remaining(&self) -> usize {
        self.b.len() - self.pos
    }
    fn u64(&mut self) -> Result<usize, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()) as usize)
    }
    fn f32s(&mut self, n: usize) -> Result<Vec<f32>, String> {
        Ok(self
            .take(n.checked_mul(4).ok_or("replay buffer data truncated")?)?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Regression cases of tests/fuzz_parsers.rs (issue 48): counts that the data cannot hold
    /// were allocated as given ("capacity overflow" panics), and ring positions were not checked
    /// against the ring's size. Each is now an error.
    #[test]
    fn hostile_buffer_bytes_are_errors() {
        let u = |xs: &[u64]| xs.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        // od 1, ad 1, 4 slots per ring, 2^62 rings in 32 bytes.
        let e = ReplayBuffer::from_bytes(&u(&[1, 1, 4, 1 << 62])).unwrap_err();
        assert!(e.contains("rings"), "{e}");
        // One ring whose head lies past what it stores.
        let mut bytes = u(&[1, 1, 4, 1, 3, 0, 1]);
        bytes.extend([0u8; 40]);
        let e = ReplayBuffer::from_bytes(&bytes).unwrap_err();
        assert!(e.contains("do not fit"), "{e}");
        // A length whose byte count overflows.
        let e = ReplayBuffer::from_bytes(&u(&[1 << 62, 1, u64::MAX, 1, 0, 0, u64::MAX])).unwrap_err();
        assert!(e.contains("too large"), "{e}");
        // A buffer round-trips and keeps its shape.
        let mut buf = ReplayBuffer::new(8, 2, 3, 1);
        buf.add(1, &[1.0, 2.0, 3.0], &[0.5], 1.0, &[2.0, 3.0, 4.0], false, false).unwrap();
        let back = ReplayBuffer::from_bytes(&buf.to_bytes()).unwrap();
        assert_eq!(back.shape(), buf.shape());
    }

    /// Two envs, short episodes, a small ring that wraps: every sampled transition must be one
    /// that was added, with its own next observation.
    #[test]
    fn samples_are_added_transitions_with_their_next_obs() {
        let mut buf = ReplayBuffer::new(40, 2, 3, 1);
        let mut added = std::collections::HashMap::new();
        let mut t = [0.0f64; 2];
        for step in 0..100 {
            for e in 0..2 {
                let obs = [e as f64, t[e], step as f64];
                let ended = step % 7 == 6;
                let next = [e as f64, t[e] + 1.0, step as f64 + 0.5];
                buf.add(e, &obs, &[step as f64], step as f64 * 0.1, &next, ended && e == 0, ended).unwrap();
                added.insert((e, step), (next, ended && e == 0));
                t[e] = if ended { 100.0 + step as f64 } else { t[e] + 1.0 };
            }
        }
        assert_eq!(buf.len(), 40);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut batch = Batch::new(64, 3, 1);
        buf.sample(&mut rng, 64, &mut batch);
        for b in 0..64 {
            let e = batch.obs[b * 3] as usize;
            let step = batch.act[b] as usize;
            assert!(step >= 80, "old transitions were overwritten: step {step}");
            let (next, term) = added[&(e, step)];
            let got: Vec<f64> = batch.next_obs[b * 3..b * 3 + 3].iter().map(|&x| x as f64).collect();
            // Continuing episodes read the following transition's obs (same values by construction).
            assert_eq!(got[0], next[0]);
            assert_eq!(got[1], next[1], "env {e} step {step}");
            assert_eq!(batch.done[b], if term { 1.0 } else { 0.0 });
            assert!((batch.rew[b] - step as f32 * 0.1).abs() < 1e-5);
        }
    }

    /// Two envs, episodes of 7 steps (env 0's terminate, env 1's are truncated), a ring that
    /// wraps: every sampled window is a run of consecutive added transitions of one env that
    /// stops at its episode's end or the newest transition, bootstrapping from the right
    /// observation with the right `live`.
    #[test]
    fn windows_are_consecutive_transitions_of_one_episode() {
        let mut buf = ReplayBuffer::new(60, 2, 2, 1);
        for step in 0..100 {
            for e in 0..2 {
                let ended = step % 7 == 6;
                let (obs, next) = ([e as f64, step as f64], [e as f64, step as f64 + 1.0]);
                buf.add(e, &obs, &[step as f64], step as f64 * 0.5, &next, ended && e == 0, ended).unwrap();
            }
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut b = WindowBatch::new(200, 4, 2, 1);
        buf.sample_windows(&mut rng, 0.0, &mut b);
        let (mut short, mut full) = (0, 0);
        for w in 0..b.n {
            let (e, first) = (b.obs[w * 8] as usize, b.act[w * 4] as usize);
            assert!(first >= 70, "an overwritten transition: step {first}");
            for i in 0..b.len[w] {
                let r = w * 4 + i;
                assert_eq!((b.obs[r * 2] as usize, b.act[r] as usize), (e, first + i), "window {w} row {i}");
                assert_eq!(b.obs[r * 2 + 1], (first + i) as f32);
                assert_eq!(b.rew[r], (first + i) as f32 * 0.5);
                // Only a window's last transition may end an episode.
                assert!(i + 1 == b.len[w] || (first + i) % 7 != 6, "window {w} crosses an episode's end");
            }
            let last = first + b.len[w] - 1;
            let ends = last % 7 == 6;
            assert!(b.len[w] == 4 || ends || last == 99, "window {w} of {} steps from {first}", b.len[w]);
            assert_eq!(b.last_obs[w * 2 + 1], (last + 1) as f32, "window {w} bootstraps from the wrong obs");
            assert_eq!(b.live[w], if ends && e == 0 { 0.0 } else { 1.0 });
            for r in b.len[w]..4 {
                assert_eq!((b.rew[w * 4 + r], b.act[w * 4 + r]), (0.0, 0.0), "padding rows are zero");
            }
            if b.len[w] < 4 {
                short += 1
            } else {
                full += 1
            }
        }
        assert!(short > 20 && full > 20, "{short} short and {full} full windows");
    }

    /// The recency weighting: with decay k per transition, a start's age is truncated-geometric,
    /// mean about 1/k here (the ring is much longer than 1/k); decay 0 is uniform over the ring.
    #[test]
    fn window_starts_weight_recent_transitions() {
        let mut buf = ReplayBuffer::new(5000, 1, 1, 1);
        for step in 0..5000 {
            buf.add(0, &[step as f64], &[0.0], 0.0, &[step as f64 + 1.0], false, false).unwrap();
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut b = WindowBatch::new(20_000, 1, 1, 1);
        let mean_age = |b: &WindowBatch| b.obs.iter().map(|&x| 4999.0 - x as f64).sum::<f64>() / b.n as f64;
        buf.sample_windows(&mut rng, 0.01, &mut b);
        let m = mean_age(&b);
        assert!((m - 99.5).abs() < 3.0, "mean age {m} with decay 0.01");
        buf.sample_windows(&mut rng, 0.0, &mut b);
        let m = mean_age(&b);
        assert!((m - 2499.5).abs() < 40.0, "mean age {m} uniform");
    }

    /// `cut` ends a stream at its newest transition: a window stops there and bootstraps from that
    /// transition's own next observation, not the next stored one.
    #[test]
    fn cut_ends_a_stream_without_terminating_it() {
        let mut buf = ReplayBuffer::new(10, 1, 1, 1);
        buf.add(0, &[0.0], &[0.0], 0.0, &[1.0], false, false).unwrap();
        buf.cut(0);
        buf.add(0, &[50.0], &[1.0], 0.0, &[51.0], false, false).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut b = WindowBatch::new(50, 2, 1, 1);
        buf.sample_windows(&mut rng, 0.0, &mut b);
        for w in 0..b.n {
            assert_eq!(b.len[w], 1);
            assert_eq!(b.live[w], 1.0);
            assert_eq!(b.last_obs[w], b.obs[w * 2] + 1.0);
        }
        let mut t = Batch::new(50, 1, 1);
        buf.sample(&mut rng, 50, &mut t);
        assert!(t.next_obs.iter().zip(&t.obs).all(|(n, o)| *n == o + 1.0 && t.done[0] == 0.0));
    }

    #[test]
    fn refuses_non_finite_values() {
        let mut buf = ReplayBuffer::new(10, 1, 2, 1);
        assert_eq!(
            buf.add(0, &[0.0, f64::NAN], &[0.0], 0.0, &[0.0, 0.0], false, false),
            Err(BufferError::NotFinite { env: 0, field: "obs" })
        );
        assert_eq!(
            buf.add(0, &[0.0, 0.0], &[0.0], f64::INFINITY, &[0.0, 0.0], false, false),
            Err(BufferError::NotFinite { env: 0, field: "reward" })
        );
        assert!(buf.add(0, &[0.0], &[0.0], 0.0, &[0.0, 0.0], false, false).is_err());
        assert!(buf.is_empty());
    }

    #[test]
    fn round_trips_through_bytes() {
        let mut buf = ReplayBuffer::new(20, 2, 2, 2);
        for s in 0..30 {
            for e in 0..2 {
                let x = s as f64 + e as f64 * 0.5;
                buf.add(e, &[x, -x], &[0.1 * x, 0.2], x, &[x + 1.0, -x - 1.0], s % 5 == 4, s % 5 == 4).unwrap();
            }
        }
        let back = ReplayBuffer::from_bytes(&buf.to_bytes()).unwrap();
        let mut r1 = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut r2 = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut b1, mut b2) = (Batch::new(32, 2, 2), Batch::new(32, 2, 2));
        buf.sample(&mut r1, 32, &mut b1);
        back.sample(&mut r2, 32, &mut b2);
        assert_eq!(b1.obs, b2.obs);
        assert_eq!(b1.next_obs, b2.next_obs);
        assert_eq!(b1.done, b2.done);
        assert!(ReplayBuffer::from_bytes(&buf.to_bytes()[..50]).is_err());
    }

    #[test]
    fn humanoid_million_fits_two_gigabytes() {
        // Humanoid-v4 sizes (376 obs, 17 actions), an episode end every 20 transitions (short
        // episodes are the worst case for the side table).
        let mut buf = ReplayBuffer::new(20_000, 2, 376, 17);
        let obs = vec![0.5; 376];
        let act = vec![0.1; 17];
        for s in 0..10_000 {
            for e in 0..2 {
                buf.add(e, &obs, &act, 1.0, &obs, s % 20 == 19, s % 20 == 19).unwrap();
            }
        }
        let per = buf.bytes_per_transition();
        assert!(per * 1e6 <= 2e9, "{per} bytes per transition");
        assert!(per < 4.0 * 2.0 * 376.0, "no cheaper than storing next_obs twice: {per}");
    }
}
