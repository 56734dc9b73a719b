//! `metrics.csv` as a run writes it (one row per evaluation; its columns per algorithm family)
//! and the progress bar.

use crate::algo::{Family, UpdateStats};
use anyhow::{Context, Result};
use std::io::Write;
use std::path::Path;

/// The columns of an off-policy run's `metrics.csv` (one row per evaluation): `q_loss` the
/// critics' mean loss, `scale` otr's trust-region scale C or sac's alpha, `mean_q` the batch's
/// mean Q, `eval_avg_mean`/`eval_avg_std` the evaluation of the policy's running average
/// (`policy_average`; NaN without one), `kl_max` the largest per-step KL(pi_new || pi_old) of the
/// gradient steps since the previous row (`kl` is the last step's; NaN for an algorithm without
/// one), `log_std_low` the smallest log-std coordinate before the clamp of any state in those
/// steps' batches (a state-dependent head: otr, sac; NaN otherwise) (docs/cli.md, "metrics.csv").
pub const CSV_HEADER: &str = "step,wall_s,eval_mean,eval_std,q_loss,pi_loss,scale,log_std,mean_q,fps,episodes,\
train_return,bytes_per_transition,adv_max,adv_c_median,log_std_at_max,log_std_at_min,mu_abs,kl,entropy,alpha,step_frac,unstable,\
eval_avg_mean,eval_avg_std,kl_max,log_std_low";

/// The columns of an on-policy run's `metrics.csv`: where the off-policy header has the critic's
/// quantities it has the value function's (`v_loss`, `mean_v`) and the policy update's KL.
pub const ON_POLICY_CSV_HEADER: &str = "step,wall_s,eval_mean,eval_std,v_loss,pi_loss,kl_update,log_std,mean_v,fps,\
episodes,train_return,bytes_per_transition,adv_max,adv_c_median,log_std_at_max,log_std_at_min,mu_abs,kl,entropy,alpha,\
step_frac,unstable";

/// The columns of a path-consistency (trust-pcl) run's `metrics.csv`: `v_loss` the batch's mean
/// squared consistency error, `lambda` the relative-entropy regulariser, `mean_v` the batch's
/// mean V(s_t).
pub const PATH_CONSISTENCY_CSV_HEADER: &str =
    "step,wall_s,eval_mean,eval_std,v_loss,pi_loss,lambda,log_std,mean_v,fps,\
episodes,train_return,bytes_per_transition,adv_max,adv_c_median,log_std_at_max,log_std_at_min,mu_abs,kl,entropy,alpha,\
step_frac,unstable";

/// The header of a family's `metrics.csv`.
pub fn csv_header(family: Family) -> &'static str {
    match family {
        Family::OffPolicy => CSV_HEADER,
        Family::OnPolicy => ON_POLICY_CSV_HEADER,
        Family::PathConsistency => PATH_CONSISTENCY_CSV_HEADER,
    }
}

/// One row of `metrics.csv`.
pub struct MetricsRow {
    pub step: usize,
    pub wall_s: f64,
    /// Evaluation mean and std of the return.
    pub eval: (f64, f64),
    /// The same of the policy's running average, written last where the family has its columns.
    pub eval_average: Option<(f64, f64)>,
    pub stats: UpdateStats,
    pub fps: f64,
    pub episodes: usize,
    /// Mean return of the last (up to) 10 training episodes; NaN before the first ends.
    pub train_return: f64,
    pub bytes_per_transition: f64,
    /// Transitions the env's instability guard caught so far (kept out of the buffer or batch).
    pub unstable: usize,
    /// The largest per-step KL since the previous row, written last where the family has the
    /// column (off-policy).
    pub kl_max: Option<f32>,
    /// The smallest batch-state log-std since the previous row, after `kl_max` (off-policy).
    pub log_std_low: Option<f32>,
}

impl MetricsRow {
    pub fn write(&self, w: &mut impl Write) -> std::io::Result<()> {
        let st = &self.stats;
        write!(
            w,
            "{},{:.3},{:.4},{:.4},{:.6},{:.6e},{:.6},{:.6},{:.4},{:.1},{},{:.4},{:.1}",
            self.step,
            self.wall_s,
            self.eval.0,
            self.eval.1,
            st.q_loss,
            st.pi_loss,
            st.scale,
            st.mean_log_std,
            st.mean_q,
            self.fps,
            self.episodes,
            self.train_return,
            self.bytes_per_transition
        )?;
        for v in st.diag.values() {
            write!(w, ",{v:.6e}")?;
        }
        write!(w, ",{}", self.unstable)?;
        if let Some((mean, std)) = self.eval_average {
            write!(w, ",{mean:.4},{std:.4}")?;
        }
        if let Some(kl_max) = self.kl_max {
            write!(w, ",{kl_max:.6e}")?;
        }
        if let Some(low) = self.log_std_low {
            write!(w, ",{low:.6}")?;
        }
        writeln!(w)
    }
}

/// Mean of the recent training returns; NaN before the first episode ends.
pub fn mean_or_nan<'a>(xs: impl ExactSizeIterator<Item = &'a f64>) -> f64 {
    let n = xs.len();
    if n == 0 {
        f64::NAN
    } else {
        xs.sum::<f64>() / n as f64
    }
}

/// What a training loop writes as it goes: rows appended to `metrics.csv`, the progress bar
/// (position, ETA and the last evaluation), and the two clocks of a row: wall seconds over the
/// whole run (earlier sessions of a resumed run included) and env steps per second since the
/// previous row.
pub struct RunLog {
    csv: std::fs::File,
    csv_path: std::path::PathBuf,
    bar: Option<indicatif::ProgressBar>,
    rate: std::cell::RefCell<RecentRate>,
    total_steps: usize,
    t0: std::time::Instant,
    wall_before: f64,
    last_row: (std::time::Instant, usize),
}

impl RunLog {
    /// Append to `out/metrics.csv` (made by [`super::checkpoint::create`]) from `step`, after `wall_before` seconds
    /// of earlier sessions; with a progress bar to `total_steps` if `progress`.
    pub fn open(out: &Path, total_steps: usize, step: usize, wall_before: f64, progress: bool) -> Result<Self> {
        let csv_path = out.join("metrics.csv");
        let csv = std::fs::OpenOptions::new()
            .append(true)
            .open(&csv_path)
            .with_context(|| format!("cannot open {}", csv_path.display()))?;
        let bar = progress.then(|| progress_bar(total_steps as u64));
        let now = std::time::Instant::now();
        let rate = std::cell::RefCell::new(RecentRate::new(RATE_WINDOW));
        let log = RunLog { csv, csv_path, bar, rate, total_steps, t0: now, wall_before, last_row: (now, step) };
        log.set_position(step);
        Ok(log)
    }

    pub fn set_position(&self, step: usize) {
        if let Some(b) = &self.bar {
            let step = step.min(self.total_steps);
            b.set_position(step as u64);
            let now = std::time::Instant::now();
            let mut rate = self.rate.borrow_mut();
            if rate.push(now, step) {
                b.set_prefix(rate.describe(self.total_steps - step));
            }
        }
    }

    /// Wall seconds of the run so far, earlier sessions included.
    pub fn wall_s(&self) -> f64 {
        self.wall_before + self.t0.elapsed().as_secs_f64()
    }

    /// The wall time and the env steps per second since the previous row, for a row at `step`.
    pub fn clocks(&mut self, step: usize) -> (f64, f64) {
        let now = std::time::Instant::now();
        let fps = (step - self.last_row.1) as f64 / now.duration_since(self.last_row.0).as_secs_f64().max(1e-9);
        self.last_row = (now, step);
        (self.wall_s(), fps)
    }

    /// Append `row` (flushed, so the file is current while the run goes on) and show its
    /// evaluation and the best so far on the bar.
    pub fn write(&mut self, row: &MetricsRow, best: Option<f64>) -> Result<()> {
        row.write(&mut self.csv)
            .and_then(|()| self.csv.flush())
            .with_context(|| format!("cannot append to {}", self.csv_path.display()))?;
        if let Some(b) = &self.bar {
            let best = best.unwrap_or(row.eval.0);
            b.set_message(format!("eval {:.1} ± {:.1} (best {best:.1})", row.eval.0, row.eval.1));
        }
        Ok(())
    }

    /// Close the bar; the run's wall seconds so far.
    pub fn finish(self) -> f64 {
        if let Some(b) = &self.bar {
            b.finish();
        }
        self.wall_s()
    }
}

/// The span of the progress bar's rate: long enough to smooth evaluations out, short enough
/// that the fast random warm-up (or a resume's jump) is forgotten soon after it ends.
const RATE_WINDOW: std::time::Duration = std::time::Duration::from_secs(30);

/// Env steps per second over the last `window` of wall time, from (time, step) samples taken at
/// most once a second: the progress bar's rate and ETA. indicatif's own estimate weights the
/// whole run, so after the random warm-up it promised a run ending in half the time it took.
pub struct RecentRate {
    window: std::time::Duration,
    samples: std::collections::VecDeque<(std::time::Instant, usize)>,
}

impl RecentRate {
    pub fn new(window: std::time::Duration) -> Self {
        RecentRate { window, samples: std::collections::VecDeque::with_capacity(window.as_secs() as usize + 2) }
    }

    /// Record `step` at `now` if a second has passed since the last sample; whether it did.
    pub fn push(&mut self, now: std::time::Instant, step: usize) -> bool {
        if self.samples.back().is_some_and(|&(t, _)| now.duration_since(t) < std::time::Duration::from_secs(1)) {
            return false;
        }
        while self.samples.len() > 1 && now.duration_since(self.samples[0].0) > self.window {
            self.samples.pop_front();
        }
        self.samples.push_back((now, step));
        true
    }

    /// Steps per second between the oldest and newest samples (None before two samples).
    pub fn per_second(&self) -> Option<f64> {
        let (&(t0, s0), &(t1, s1)) = (self.samples.front()?, self.samples.back()?);
        let dt = t1.duration_since(t0).as_secs_f64();
        (dt > 0.0).then(|| s1.saturating_sub(s0) as f64 / dt)
    }

    /// "123 steps/s, ETA 1h02m" for `remaining` steps.
    pub fn describe(&self, remaining: usize) -> String {
        match self.per_second() {
            Some(r) if r > 0.0 => {
                let eta = (remaining as f64 / r).round() as u64;
                let (h, m, s) = (eta / 3600, eta / 60 % 60, eta % 60);
                let eta = if h > 0 { format!("{h}h{m:02}m") } else { format!("{m}m{s:02}s") };
                format!("{r:.0} steps/s, ETA {eta}")
            }
            _ => "measuring rate".into(),
        }
    }
}

fn progress_bar(total: u64) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(total);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} steps, {prefix} | {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    /// After a fast warm-up (10k steps in 2 s) and a minute at 20 steps/s, the rate is the recent
    /// 20/s, not the run's average, and the ETA follows from it.
    #[test]
    fn progress_rate_forgets_the_warm_up() {
        let t0 = Instant::now();
        let mut r = RecentRate::new(Duration::from_secs(30));
        assert_eq!(r.describe(100), "measuring rate");
        assert!(r.push(t0, 0));
        assert!(!r.push(t0 + Duration::from_millis(500), 2_500), "at most one sample a second");
        assert!(r.push(t0 + Duration::from_secs(2), 10_000));
        for i in 1..=60 {
            r.push(t0 + Duration::from_secs(2 + i), 10_000 + 20 * i as usize);
        }
        let rate = r.per_second().unwrap();
        assert!((rate - 20.0).abs() < 1e-9, "{rate}");
        assert_eq!(r.describe(72_000), "20 steps/s, ETA 1h00m");
        assert_eq!(r.describe(1_230), "20 steps/s, ETA 1m02s");
    }
}
