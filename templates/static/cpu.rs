//! Run-time detection of the processor's vector instructions, for the MLP's
//! batch kernels ([`crate::residual::forward_jac_batch`]). `no_std`, so done
//! here with `cpuid` and `xgetbv`, as the standard library does it.
//!
//! This file does not depend on the spec: codegen copies it verbatim from
//! `templates/static/cpu.rs`.

#[cfg(target_arch = "x86_64")]
use core::sync::atomic::{AtomicU8, Ordering};

/// 0: not checked yet, 1: no, 2: yes.
#[cfg(target_arch = "x86_64")]
static AVX2_FMA: AtomicU8 = AtomicU8::new(0);

/// Whether the processor has AVX2 and FMA and the operating system saves the
/// 256-bit registers; checked at the first call, then cached.
#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn has_avx2_fma() -> bool {
    match AVX2_FMA.load(Ordering::Relaxed) {
        1 => false,
        2 => true,
        _ => {
            let yes = detect();
            AVX2_FMA.store(if yes { 2 } else { 1 }, Ordering::Relaxed);
            yes
        }
    }
}

/// The CPUID and XCR0 checks behind [`has_avx2_fma`].
#[cfg(target_arch = "x86_64")]
#[allow(unused_unsafe)] // cpuid is an unsafe fn before Rust 1.89, safe after.
fn detect() -> bool {
    use core::arch::x86_64::{__cpuid, __cpuid_count};
    // SAFETY: the cpuid instruction exists on every x86-64 processor.
    let max_leaf = unsafe { __cpuid(0) }.eax;
    if max_leaf < 7 {
        return false;
    }
    // SAFETY: as above; leaf 1 exists since the maximum leaf is at least 7.
    let leaf1 = unsafe { __cpuid(1) };
    let (fma, osxsave, avx) = (leaf1.ecx & (1 << 12) != 0, leaf1.ecx & (1 << 27) != 0, leaf1.ecx & (1 << 28) != 0);
    if !(fma && osxsave && avx) {
        return false;
    }
    // SAFETY: OSXSAVE is set (checked just above), so xgetbv is available, which
    // is what `xcr0` requires.
    let xcr0 = unsafe { xcr0() };
    if xcr0 & 0b110 != 0b110 {
        // The OS does not save the SSE and AVX register state.
        return false;
    }
    // SAFETY: cpuid exists on every x86-64 processor, and leaf 7 is at most the
    // maximum leaf (checked above).
    let leaf7 = unsafe { __cpuid_count(7, 0) };
    leaf7.ebx & (1 << 5) != 0
}

/// The extended control register 0 (which register states the OS saves).
///
/// # Safety
/// The processor must report OSXSAVE.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "xsave")]
unsafe fn xcr0() -> u64 {
    core::arch::x86_64::_xgetbv(0)
}
