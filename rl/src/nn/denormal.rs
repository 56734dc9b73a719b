//! Subnormal f32s flushed to zero for a scope: [`FlushDenormals`].
//!
//! Why: Adam's first moment of a parameter whose gradient has gone to exactly zero (a dead ReLU
//! unit) decays by `beta1` every step into the subnormal range (below `f32::MIN_POSITIVE`,
//! 1.2e-38), where it stays for good once `(1 - beta1) * m` rounds to zero (m under five units of
//! the smallest subnormal for beta1 = 0.9); otr's policy gradients are so small (its
//! second moments sit at 1e-10 and below) that their squares underflow too.
//! x86 cores take a microcode assist of ~100 cycles on every operation with a subnormal input or
//! output. In an otr Hopper-v4 run's checkpoint at 52k steps, 25-29% of the critics' first moments
//! and 37% of the policy's were subnormal, and a profile of live runs put `Adam::step` at 8% (otr) and 24%
//! (sac) of the whole training loop, for ~2 flops per parameter of arithmetic. This is what
//! PyTorch's `torch.set_flush_denormal(True)` does (it sets the same two MXCSR bits).
//!
//! The flush changes nothing a run can see. A decaying moment now stops at ~1e-37 (where
//! `(1 - beta1) * m` would be subnormal and flushes) instead of at a few units of 1.4e-45, and
//! either moves a parameter by at most `lr * 1.2e-37 / eps` = 1.2e-32 a step (lr 1e-3, eps 1e-8),
//! below the f32 resolution of any parameter larger than 1e-25; a squared gradient below 1.2e-38
//! adds nothing to a `v` that `eps` = 1e-8 already dominates in the denominator.

/// While alive, the current thread's SSE arithmetic flushes subnormal results to zero (FTZ) and
/// reads subnormal inputs as zero (DAZ); dropping it restores the previous mode. On targets other
/// than x86_64 it does nothing (their cores handle subnormals without a trap, or the mode is
/// left as the platform set it).
#[must_use = "the mode is restored when this is dropped"]
pub struct FlushDenormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

#[cfg(target_arch = "x86_64")]
const FTZ_DAZ: u32 = (1 << 15) | (1 << 6);

impl FlushDenormals {
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let saved = read_mxcsr();
            write_mxcsr(saved | FTZ_DAZ);
            Self { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Self {}
    }
}

impl Default for FlushDenormals {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for FlushDenormals {
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        write_mxcsr(self.saved);
    }
}

// `_mm_getcsr` / `_mm_setcsr` are deprecated in favour of inline assembly. Neither block is
// `nomem`, so the compiler keeps the loads and stores of the flushed loop between them.
#[cfg(target_arch = "x86_64")]
fn read_mxcsr() -> u32 {
    let mut csr = 0u32;
    // SAFETY: stmxcsr writes the 4-byte control word to a valid, aligned local.
    unsafe { std::arch::asm!("stmxcsr [{}]", in(reg) &mut csr, options(nostack, preserves_flags)) };
    csr
}

#[cfg(target_arch = "x86_64")]
fn write_mxcsr(csr: u32) {
    // SAFETY: ldmxcsr reads a valid 4-byte local; the value is a saved control word or one with
    // only FTZ and DAZ added, which every x86_64 core supports (DAZ since SSE2).
    unsafe { std::arch::asm!("ldmxcsr [{}]", in(reg) &csr, options(nostack, preserves_flags)) };
}

#[cfg(test)]
mod tests {
    use super::FlushDenormals;
    use std::hint::black_box;

    #[test]
    fn subnormals_flush_inside_the_scope_only() {
        let tiny = black_box(f32::MIN_POSITIVE);
        let before = black_box(tiny) * black_box(0.5);
        assert!(before > 0.0 && before < f32::MIN_POSITIVE, "subnormal results outside the scope");
        {
            let _flush = FlushDenormals::new();
            let inside = black_box(tiny) * black_box(0.5);
            #[cfg(target_arch = "x86_64")]
            assert_eq!(inside, 0.0, "FTZ: a subnormal result is zero");
            let read = black_box(before) + black_box(0.0);
            #[cfg(target_arch = "x86_64")]
            assert_eq!(read, 0.0, "DAZ: a subnormal input reads as zero");
            let _ = (inside, read);
        }
        let after = black_box(tiny) * black_box(0.5);
        assert_eq!(after, before, "the mode is restored on drop");
    }
}
