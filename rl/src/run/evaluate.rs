//! The one evaluation of every run: deterministic episodes on envs of their own, apart from
//! those that collect experience.

use crate::config::TrainConfig;
use crate::data::ObsNormalizer;
use anyhow::Result;
use robots::VecEnv;

/// A run's evaluation: `eval_episodes` envs of its task with their buffers, made once, one
/// episode per env each time.
pub struct Evaluation {
    venv: VecEnv,
    obs32: Vec<f32>,
    act: Vec<f64>,
    ret: Vec<f64>,
    done: Vec<bool>,
}

impl Evaluation {
    /// `cfg.eval_episodes` envs of `cfg.env` with its keyword parameters.
    pub fn new(cfg: &TrainConfig) -> Result<Self> {
        let e = cfg.eval_episodes;
        let venv = VecEnv::new(&cfg.env, &cfg.env_kwargs, e)?;
        let (od, ad) = (venv.obs_dim(), venv.action_dim());
        Ok(Evaluation {
            obs32: vec![0.0; e * od],
            act: vec![0.0; e * ad],
            ret: vec![0.0; e],
            done: vec![false; e],
            venv,
        })
    }

    /// Episodes each evaluation runs (the envs' count, the rows `act` gets).
    pub fn episodes(&self) -> usize {
        self.venv.num_envs()
    }

    /// Mean and standard deviation of the return of one episode per env, instance i seeded
    /// `seed + i` (so a resumed run evaluates on the same episodes as an uninterrupted one),
    /// observations through the frozen normaliser `norm` if any. `act` writes the policy's
    /// deterministic actions for a batch of observations (row-major, one row per env).
    pub fn run(
        &mut self,
        norm: Option<&ObsNormalizer>,
        seed: u64,
        mut act: impl FnMut(&[f32], &mut [f64]),
    ) -> Result<(f64, f64)> {
        self.venv.reset(Some(seed));
        self.ret.fill(0.0);
        self.done.fill(false);
        while self.done.iter().any(|d| !d) {
            crate::data::normalize(norm, self.venv.obs(), &mut self.obs32);
            act(&self.obs32, &mut self.act);
            self.venv.step(&self.act)?;
            for i in 0..self.ret.len() {
                if !self.done[i] {
                    self.ret[i] += self.venv.rewards()[i];
                    self.done[i] = self.venv.done(i);
                }
            }
        }
        Ok(super::mean_std(&self.ret))
    }
}
