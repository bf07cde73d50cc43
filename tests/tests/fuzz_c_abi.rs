//! Fuzzing the C ABI (`generated/asv_capi`, ABI version 3) through its exported
//! functions: random sequences of calls, in any order (a step before
//! `asv_initialize`, `asv_applied` before any step, compensation changed
//! mid-run), with NaN and infinite numbers, null pointers and wrong lengths
//! where a function takes a length. Every call must return a status the header
//! documents and never `ASV_ERR_INTERNAL` (a caught panic: a bug); a step that
//! completes writes a finite command within the bounds; the counters only grow;
//! `asv_last_error` is always a valid string. Buffers are always as long as the
//! header says (what the caller promises in `# Safety`); only the stated
//! lengths lie.
//!
//! Fixed proptest seed and a watchdog, as in `fuzz.rs` (`PROPTEST_CASES=N` runs more).

mod mutate;

use asv_capi::*;
use mutate::{config, Watchdog};
use proptest::prelude::*;
use proptest::test_runner::TestRunner;
use rand::{Rng, SeedableRng};
use std::ffi::CStr;
use std::time::Duration;

const NX: usize = 6;
const NU: usize = 4;
const N: usize = 40;
/// Every status `asv.h` defines (`ERR_INTERNAL`, -5, is left out: it means a bug).
const DOCUMENTED: &[i32] = &[0, 1, 2, 3, 4, 5, -1, -2, -3, -4, -6];

/// Numbers a fault can put into an array.
fn bad_number() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(1e300),
        Just(-1e300),
        Just(0.0),
        -100.0..100.0f64
    ]
}

/// An array: moderate finite numbers from `seed`, then the corruptions
/// `(index, value)` at their indices modulo the length.
#[derive(Clone, Debug)]
struct Data {
    seed: u64,
    corrupt: Vec<(usize, f64)>,
}

impl Data {
    fn make(&self, len: usize, spread: f64) -> Vec<f64> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(self.seed);
        let mut v: Vec<f64> = (0..len).map(|_| rng.random_range(-spread..spread)).collect();
        if len > 0 {
            for (i, x) in &self.corrupt {
                v[i % len] = *x;
            }
        }
        v
    }
}

fn data() -> impl Strategy<Value = Data> {
    (any::<u64>(), prop::collection::vec((any::<usize>(), bad_number()), 0..3))
        .prop_map(|(seed, corrupt)| Data { seed, corrupt })
}

#[derive(Clone, Debug)]
enum Op {
    Initialize(Data),
    Step { x_ref: Data, u_ref: Data, x_hat: Data, null: u8 },
    Applied(Data, Data),
    Feedforward { x_ref: Data, states: usize, x_extra: usize, u_len: usize },
    SetCompensation(f64, f64),
    SetWeights(usize, Data),
    StageOffsets(Data),
    Iterate(Data),
    NullHandle(u8),
}

fn op() -> impl Strategy<Value = Op> {
    let small = prop_oneof![Just(0.0), Just(0.1), 0.0..0.5f64, bad_number()];
    prop_oneof![
        1 => data().prop_map(Op::Initialize),
        4 => (data(), data(), data(), 0u8..8).prop_map(|(x_ref, u_ref, x_hat, null)| Op::Step { x_ref, u_ref, x_hat, null }),
        2 => (data(), data()).prop_map(|(x, u)| Op::Applied(x, u)),
        2 => (data(), 0usize..6, 0usize..8, 0usize..30)
            .prop_map(|(x_ref, states, x_extra, u_len)| Op::Feedforward { x_ref, states, x_extra, u_len }),
        1 => (small.clone(), small).prop_map(|(d, l)| Op::SetCompensation(d, l)),
        1 => (prop_oneof![Just(asv::RESIDUAL_WEIGHTS), 0usize..20, Just(asv::RESIDUAL_WEIGHTS + 1)], data())
            .prop_map(|(len, d)| Op::SetWeights(len, d)),
        1 => data().prop_map(Op::StageOffsets),
        1 => data().prop_map(Op::Iterate),
        1 => (0u8..6).prop_map(Op::NullHandle),
    ]
}

fn documented(what: &str, status: i32) -> Result<(), TestCaseError> {
    prop_assert!(DOCUMENTED.contains(&status), "{what} returned {status}, which the header does not define");
    // SAFETY: asv_status_name takes any code and returns a static string.
    let name = unsafe { CStr::from_ptr(asv_status_name(status)) };
    prop_assert_ne!(name.to_str().unwrap(), "unknown", "{} has no name", status);
    Ok(())
}

fn counters(s: *const CSolver) -> [u64; 5] {
    let mut c = [0u64; 5];
    let [a, b, d, e, f] = &mut c;
    // SAFETY: `s` is a live solver; five distinct counters.
    let status = unsafe { asv_event_counters(s, a, b, d, e, f) };
    assert_eq!(status, 0);
    c
}

/// One call on the live solver `s`; returns its status.
///
/// # Safety
/// `s` is a live solver of `asv_new`.
unsafe fn call(s: *mut CSolver, op: &Op) -> Result<(), TestCaseError> {
    let null = std::ptr::null::<f64>();
    match op {
        Op::Initialize(x) => documented("initialize", asv_initialize(s, x.make(NX, 1.0).as_ptr()))?,
        Op::Step { x_ref, u_ref, x_hat, null: which } => {
            let (x_ref, u_ref, x_hat) = (x_ref.make((N + 1) * NX, 2.0), u_ref.make(N * NU, 3.0), x_hat.make(NX, 1.0));
            let mut u = [f64::NAN; NU];
            let (xr, ur, xh) = match which {
                0 => (null, u_ref.as_ptr(), x_hat.as_ptr()),
                1 => (x_ref.as_ptr(), null, x_hat.as_ptr()),
                2 => (x_ref.as_ptr(), u_ref.as_ptr(), null),
                _ => (x_ref.as_ptr(), u_ref.as_ptr(), x_hat.as_ptr()),
            };
            let status = asv_step(s, xr, ur, xh, u.as_mut_ptr());
            documented("step", status)?;
            if *which < 3 {
                prop_assert_eq!(status, -1, "a null argument");
            } else {
                prop_assert!(status >= 0, "a step with all pointers refused: {}", status);
                let bad_ref = x_ref.iter().chain(&u_ref).any(|v| !v.is_finite());
                let bad_state = x_hat.iter().any(|v| !v.is_finite());
                if bad_state {
                    prop_assert_eq!(status, 4);
                } else if bad_ref {
                    prop_assert_eq!(status, 5);
                }
                for v in u {
                    prop_assert!(v.is_finite() && (-6.0..=6.0).contains(&v), "command {:?}", u);
                }
            }
        }
        Op::Applied(x, u) => {
            let (x, u) = (x.make(NX, 1.0), u.make(NU, 6.0));
            let status = asv_applied(s, x.as_ptr(), u.as_ptr());
            documented("applied", status)?;
            let finite = x.iter().chain(&u).all(|v| v.is_finite());
            prop_assert_eq!(status == 0, finite, "applied: {}", status);
        }
        Op::Feedforward { x_ref, states, x_extra, u_len } => {
            // The stated lengths are random (a third of them fit); the buffers are as long as stated.
            let x_len = states * NX + x_extra.saturating_sub(5);
            let x = x_ref.make(x_len, 1.0);
            let u_len = if *u_len >= 20 { (x_len / NX).saturating_sub(1) * NU } else { *u_len };
            let mut u = vec![f64::NAN; u_len];
            let status = asv_feedforward(s, x.as_ptr(), x.len(), u.as_mut_ptr(), u.len());
            documented("feedforward", status)?;
            let fits = x.len() % NX == 0 && x.len() >= 2 * NX && u.len() == (x.len() / NX - 1) * NU;
            if !fits {
                prop_assert_eq!(status, -6, "lengths {} and {}", x.len(), u.len());
            } else if x.iter().any(|v| !v.is_finite()) {
                prop_assert_eq!(status, -2);
            }
            if status == 0 {
                prop_assert!(u.iter().all(|v| v.is_finite() && v.abs() <= 6.0), "{:?}", u);
            } else {
                prop_assert!(u.iter().all(|v| v.is_nan()), "a refused feedforward wrote");
            }
        }
        Op::SetCompensation(delay, lag) => {
            let status = asv_set_compensation(s, *delay, *lag);
            documented("set_compensation", status)?;
            let valid = [delay, lag].iter().all(|v| v.is_finite() && (0.0..=N as f64 * asv::DT).contains(*v));
            prop_assert_eq!(status == 0, valid, "compensation {} {}: {}", delay, lag, status);
        }
        Op::SetWeights(len, d) => {
            let w = d.make(*len, 0.1);
            documented("set_weights", asv_set_weights(s, w.as_ptr(), w.len()))?;
        }
        Op::StageOffsets(d) => {
            documented("set_stage_offsets", asv_set_stage_offsets(s, d.make(N * NX, 0.01).as_ptr()))?;
            if d.seed % 3 == 0 {
                documented("clear_stage_offsets", asv_clear_stage_offsets(s))?;
            }
        }
        Op::Iterate(x) => documented("iterate", asv_iterate(s, x.make(NX, 1.0).as_ptr()))?,
        Op::NullHandle(which) => {
            let (x, mut out) = ([0.0; (N + 1) * NX], [0.0; N * NU]);
            let h = std::ptr::null_mut();
            let status = match which {
                0 => asv_step(h, x.as_ptr(), out.as_ptr(), x.as_ptr(), out.as_mut_ptr()),
                1 => asv_initialize(h, x.as_ptr()),
                2 => asv_feedforward(h, x.as_ptr(), x.len(), out.as_mut_ptr(), out.len()),
                3 => asv_set_compensation(h, 0.1, 0.1),
                4 => asv_applied(h, x.as_ptr(), x.as_ptr()),
                _ => asv_planned_from(h, out.as_mut_ptr()),
            };
            prop_assert_eq!(status, -1, "null handle, call {}", which);
        }
    }
    Ok(())
}

/// 300 sequences of up to 10 calls on one solver each, from creation (no
/// `asv_initialize` first) to `asv_free`.
#[test]
fn c_abi_random_call_sequences() {
    let _w = Watchdog::new("c_abi_random_call_sequences", Duration::from_secs(240));
    let mut runner = TestRunner::new(config(300));
    runner
        .run(&prop::collection::vec(op(), 1..10), |ops| {
            let s = asv_new(0);
            prop_assert!(!s.is_null());
            let mut last = counters(s);
            for op in &ops {
                // SAFETY: `s` is live until the asv_free below.
                unsafe { call(s, op)? };
                let now = counters(s);
                prop_assert!(
                    now.iter().zip(&last).all(|(a, b)| a >= b),
                    "a counter went down: {:?} -> {:?}",
                    last,
                    now
                );
                last = now;
                // SAFETY: `s` is live; the string is read before the next call.
                let err = unsafe { CStr::from_ptr(asv_last_error(s)) };
                prop_assert!(err.to_str().is_ok());
            }
            // SAFETY: `s` came from asv_new and is freed once.
            unsafe { asv_free(s) };
            Ok(())
        })
        .unwrap();
}
