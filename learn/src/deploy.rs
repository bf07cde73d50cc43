//! Online learning in deployment mode: Algorithm 1 in its own thread.
//!
//! The control thread holds a [`runtime::LearnerLink`]: each step it sends the
//! measured state and the applied command, and at the start of the next step it
//! takes the newest weights, both wait-free (see [`runtime::hot_swap`]). The
//! learner thread here turns the samples into the pairs of eq. 17-19
//! ([`PairBuilder`]), takes the configured update per pair with the guard
//! rails of [`OnlineLearner`] (judged on held-out pairs, against the nominal
//! model and the pretrained network), and publishes every kept update; a
//! rolled-back one publishes nothing.
//!
//! When the learner falls behind (a slow machine, a large `steps_per_tick`, a
//! stall), the sample ring fills and the control thread drops and counts the
//! newest samples; the learner sees the gap in the step numbers and restarts
//! its window there, so no pair straddles a gap.

use crate::online::{OnlineConfig, OnlineConfigError, OnlineLearner, OnlineStats, PairBuilder, PairError};
use runtime::hot_swap::{sample_channel, weights_channel, SampleReceiver, WeightsPublisher};
use runtime::{LearnerLink, WeightsFile};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Samples the ring holds by default: 10 s at 10 Hz.
pub const DEFAULT_CAPACITY: usize = 100;

/// What the learner thread did, returned when it stops.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LearnerReport {
    /// The learner's counters (pairs, kept updates, rollbacks).
    pub learner: OnlineStats,
    /// Samples received.
    pub samples: u64,
    /// Gaps in the step numbers (dropped samples) where the window restarted.
    pub gaps: u64,
    /// Weight sets published.
    pub published: u64,
}

/// Why the learner thread could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SpawnError {
    /// The online learning settings cannot be used.
    #[error(transparent)]
    Config(#[from] OnlineConfigError),
    /// The pairs cannot be built for the network's window and outputs.
    #[error(transparent)]
    Pairs(#[from] PairError),
    /// The operating system refused the thread.
    #[error("cannot start the learner thread: {0}")]
    Thread(#[source] std::io::Error),
}

/// The running learner thread.
pub struct LearnerThread {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<LearnerReport>>,
}

/// Starts a learner thread from `pretrained` (already loaded into the
/// controller) for the nominal model of `spec`; `capacity` samples fit in the
/// ring. Returns the control thread's link and the thread.
pub fn spawn(
    spec: &codegen::Spec,
    pretrained: &WeightsFile,
    cfg: OnlineConfig,
    capacity: usize,
) -> Result<(LearnerLink, LearnerThread), SpawnError> {
    let learner = OnlineLearner::new(pretrained, cfg)?;
    let pairs = PairBuilder::new(spec, &pretrained.layout)?;
    let (tx, rx) = sample_channel(6, spec.nu(), capacity);
    let len = pretrained.flat().len();
    let (publisher, receiver) = weights_channel(len);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let nu = spec.nu();
    let handle = std::thread::Builder::new()
        .name("asv-learner".into())
        .spawn(move || learn_loop(learner, pairs, rx, publisher, nu, &flag))
        .map_err(SpawnError::Thread)?;
    Ok((LearnerLink { samples: tx, weights: receiver }, LearnerThread { stop, handle: Some(handle) }))
}

fn learn_loop(
    mut learner: OnlineLearner,
    mut pairs: PairBuilder,
    mut rx: SampleReceiver,
    mut publisher: WeightsPublisher,
    nu: usize,
    stop: &AtomicBool,
) -> LearnerReport {
    let mut report = LearnerReport::default();
    let (mut x, mut f) = ([0.0; 6], vec![0.0; nu]);
    let mut expected: Option<u64> = None;
    loop {
        let Some(step) = rx.recv(&mut x, &mut f) else {
            // Checked only when idle, so the samples sent before a stop are learned from.
            if stop.load(Ordering::Acquire) || !rx.is_connected() {
                break;
            }
            std::thread::sleep(Duration::from_micros(500));
            continue;
        };
        report.samples += 1;
        if expected.is_some_and(|e| e != step) {
            pairs.reset();
            report.gaps += 1;
        }
        expected = Some(step + 1);
        let Some((h, eps, psi)) = pairs.observe(&x, &f) else { continue };
        learner.push_at(h, eps, psi);
        if learner.step() {
            // The folded flat layout the model runs with; the learner keeps
            // outputs finite and plausible, the receiver checks finiteness again.
            let _ = publisher.publish(&learner.weights().flat());
        }
    }
    report.learner = learner.stats();
    report.published = publisher.published();
    report
}

impl LearnerThread {
    /// Stops the thread after it has learned from every sample already sent,
    /// and returns what it did (`None` if it panicked).
    pub fn stop(mut self) -> Option<LearnerReport> {
        self.stop.store(true, Ordering::Release);
        self.handle.take()?.join().ok()
    }
}

impl Drop for LearnerThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
