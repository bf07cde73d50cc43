//! The control thread's side of online learning in deployment mode: new
//! residual weights arrive from a learner thread, and the vessel's own samples
//! go back to it, without a lock, an allocation or a free on the control thread.
//!
//! - **Weights** travel through a triple buffer ([`weights_channel`]). The
//!   learner fills its private back buffer and publishes it with one atomic
//!   swap; the control thread, at the start of a step, takes the newest set
//!   with another. Neither side ever waits for the other, a set is never seen
//!   half-written (the buffer being written is never the one being read), and
//!   all three buffers are allocated once, at setup, so no allocation or free
//!   happens on either side afterwards. An `Arc` swap (arc-swap) would be
//!   lock-free too, but the control thread could then drop the last reference
//!   to an old set and free it inside the control step.
//! - **Samples** (step, measured state, applied input) travel through a bounded
//!   wait-free ring ([`sample_channel`]). When the learner falls behind and the
//!   ring is full, the newest sample is dropped and counted: the controller is
//!   never slowed by the learner.
//!
//! Each published set carries a version and a checksum of its numbers, so a
//! receiver (or a test) can prove which set a step ran with.

use crate::model::Model;
use crate::rti::{InputError, Rti};

/// One published set of residual weights, in the generated crate's flat layout.
#[derive(Clone, Debug, PartialEq)]
pub struct WeightsSet {
    /// 1 for the first published set, then counting up; 0 before any.
    pub version: u64,
    /// [`checksum`] of `flat`, computed by the publisher.
    pub checksum: u64,
    /// The weights.
    pub flat: Vec<f64>,
}

impl WeightsSet {
    /// Whether `flat` still has the checksum the publisher stored with it.
    pub fn is_intact(&self) -> bool {
        checksum(&self.flat) == self.checksum
    }
}

/// FNV-1a over the numbers' bits: equal for equal sets, different (with
/// overwhelming probability) when any number or its position differs.
pub fn checksum(flat: &[f64]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in flat {
        for b in v.to_bits().to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

/// The newest published set when it is newer than `current`, which it then becomes.
fn fresh<'a>(output: &'a mut triple_buffer::Output<WeightsSet>, current: &mut u64) -> Option<&'a WeightsSet> {
    if !output.update() {
        return None;
    }
    let set = output.peek_output_buffer();
    (set.version > *current).then(|| {
        *current = set.version;
        set
    })
}

/// The learner's end of the weights channel.
pub struct WeightsPublisher {
    input: triple_buffer::Input<WeightsSet>,
    version: u64,
}

/// The control thread's end of the weights channel.
pub struct WeightsReceiver {
    output: triple_buffer::Output<WeightsSet>,
    applied: u64,
    rejected: u64,
    current: u64,
}

/// A weights channel for sets of `len` numbers (the model's `WEIGHTS_LEN`).
/// The three buffers are allocated here, once.
pub fn weights_channel(len: usize) -> (WeightsPublisher, WeightsReceiver) {
    let empty = WeightsSet { version: 0, checksum: checksum(&vec![0.0; len]), flat: vec![0.0; len] };
    let (input, output) = triple_buffer::triple_buffer(&empty);
    (WeightsPublisher { input, version: 0 }, WeightsReceiver { output, applied: 0, rejected: 0, current: 0 })
}

impl WeightsPublisher {
    /// Publishes `flat` as the newest set and returns its version. It is copied
    /// into the back buffer (no allocation); the receiver sees it at its next
    /// poll, and never sees a set that is partly this one and partly another.
    pub fn publish(&mut self, flat: &[f64]) -> Result<u64, InputError> {
        let buffer = self.input.input_buffer_mut();
        if flat.len() != buffer.flat.len() {
            return Err(InputError::Length {
                what: "published weights",
                expected: buffer.flat.len(),
                found: flat.len(),
            });
        }
        self.version += 1;
        buffer.flat.copy_from_slice(flat);
        buffer.checksum = checksum(flat);
        buffer.version = self.version;
        self.input.publish();
        Ok(self.version)
    }

    /// Sets published so far.
    pub fn published(&self) -> u64 {
        self.version
    }
}

impl WeightsReceiver {
    /// The newest set, when one arrived since the last poll (wait-free); it
    /// becomes the version in use.
    pub fn poll(&mut self) -> Option<&WeightsSet> {
        fresh(&mut self.output, &mut self.current)
    }

    /// Takes the newest set, if one arrived, into `rti` (copied into the model's
    /// own storage; no allocation). Returns its version. A set with non-finite
    /// numbers is refused and counted (it is not offered again: the next publish
    /// is newer), and the weights in use are kept.
    pub fn apply<M: Model>(&mut self, rti: &mut Rti<M>) -> Result<Option<u64>, InputError> {
        self.apply_with(|flat| rti.set_weights(flat))
    }

    /// [`WeightsReceiver::apply`] into any model: `load` copies the newest set
    /// (if one arrived) where it runs, e.g. through a loaded library's C ABI;
    /// its error refuses the set, which is counted.
    pub fn apply_with<E>(&mut self, load: impl FnOnce(&[f64]) -> Result<(), E>) -> Result<Option<u64>, E> {
        let Some(set) = fresh(&mut self.output, &mut self.current) else {
            return Ok(None);
        };
        match load(&set.flat) {
            Ok(()) => {
                self.applied += 1;
                Ok(Some(set.version))
            }
            Err(e) => {
                self.rejected += 1;
                Err(e)
            }
        }
    }

    /// The version in use (0: none received yet).
    pub fn current(&self) -> u64 {
        self.current
    }

    /// Sets applied, and sets refused.
    pub fn counters(&self) -> (u64, u64) {
        (self.applied, self.rejected)
    }
}

/// The control thread's end of the sample channel.
pub struct SampleSender {
    producer: rtrb::Producer<f64>,
    nx: usize,
    nu: usize,
    sent: u64,
    dropped: u64,
}

/// The learner's end of the sample channel.
pub struct SampleReceiver {
    consumer: rtrb::Consumer<f64>,
    nx: usize,
    nu: usize,
}

/// A sample channel for states of `nx` and inputs of `nu` numbers, holding up
/// to `capacity` samples (allocated here, once).
pub fn sample_channel(nx: usize, nu: usize, capacity: usize) -> (SampleSender, SampleReceiver) {
    let (producer, consumer) = rtrb::RingBuffer::new(capacity.max(1) * (1 + nx + nu));
    (SampleSender { producer, nx, nu, sent: 0, dropped: 0 }, SampleReceiver { consumer, nx, nu })
}

impl SampleSender {
    /// Sends the sample of control step `step`: the measured state and the input
    /// applied from it. Wait-free; returns `false` (and counts a drop) when the
    /// ring is full or the lengths are wrong.
    pub fn send(&mut self, step: u64, x: &[f64], u: &[f64]) -> bool {
        let width = 1 + self.nx + self.nu;
        if x.len() != self.nx || u.len() != self.nu {
            self.dropped += 1;
            return false;
        }
        match self.producer.write_chunk_uninit(width) {
            Ok(chunk) => {
                // Step numbers stay exact as f64 below 2^53 (28 000 years at 10 Hz).
                let values = std::iter::once(step as f64).chain(x.iter().copied()).chain(u.iter().copied());
                chunk.fill_from_iter(values);
                self.sent += 1;
                true
            }
            Err(_) => {
                self.dropped += 1;
                false
            }
        }
    }

    /// Samples sent, and samples dropped because the learner fell behind.
    pub fn counters(&self) -> (u64, u64) {
        (self.sent, self.dropped)
    }

    /// Whether the learner's end still exists.
    pub fn is_connected(&self) -> bool {
        !self.producer.is_abandoned()
    }
}

impl SampleReceiver {
    /// The oldest waiting sample, written into `x` and `u` (of the channel's
    /// lengths); returns its step, or `None` when none is waiting.
    pub fn recv(&mut self, x: &mut [f64], u: &mut [f64]) -> Option<u64> {
        let width = 1 + self.nx + self.nu;
        let chunk = self.consumer.read_chunk(width).ok()?;
        let (a, b) = chunk.as_slices();
        let at = |i: usize| if i < a.len() { a[i] } else { b[i - a.len()] };
        let step = at(0) as u64;
        for (i, v) in x.iter_mut().enumerate().take(self.nx) {
            *v = at(1 + i);
        }
        for (i, v) in u.iter_mut().enumerate().take(self.nu) {
            *v = at(1 + self.nx + i);
        }
        chunk.commit_all();
        Some(step)
    }

    /// Samples waiting.
    pub fn waiting(&self) -> usize {
        self.consumer.slots() / (1 + self.nx + self.nu)
    }

    /// Whether the control thread's end still exists.
    pub fn is_connected(&self) -> bool {
        !self.consumer.is_abandoned()
    }
}

/// What the control thread holds to take part in online learning: it sends
/// each step's sample and applies each new set of weights.
pub struct LearnerLink {
    /// Samples to the learner.
    pub samples: SampleSender,
    /// Weights from the learner.
    pub weights: WeightsReceiver,
}

/// The link's counters, for reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LinkCounters {
    /// Samples sent to the learner.
    pub samples_sent: u64,
    /// Samples dropped because the learner fell behind.
    pub samples_dropped: u64,
    /// Weight sets taken into the model.
    pub weights_applied: u64,
    /// Weight sets refused (non-finite numbers).
    pub weights_rejected: u64,
    /// The version in use.
    pub weights_version: u64,
}

impl LearnerLink {
    /// The counters of both directions.
    pub fn counters(&self) -> LinkCounters {
        let (samples_sent, samples_dropped) = self.samples.counters();
        let (weights_applied, weights_rejected) = self.weights.counters();
        LinkCounters {
            samples_sent,
            samples_dropped,
            weights_applied,
            weights_rejected,
            weights_version: self.weights.current(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_arrive_in_order_and_a_full_ring_drops_the_newest() {
        let (mut tx, mut rx) = sample_channel(2, 1, 3);
        for k in 0..5u64 {
            let sent = tx.send(k, &[k as f64, -(k as f64)], &[0.5 * k as f64]);
            assert_eq!(sent, k < 3);
        }
        assert_eq!(tx.counters(), (3, 2));
        assert_eq!(rx.waiting(), 3);
        let (mut x, mut u) = ([0.0; 2], [0.0; 1]);
        for k in 0..3u64 {
            assert_eq!(rx.recv(&mut x, &mut u), Some(k));
            assert_eq!((x, u), ([k as f64, -(k as f64)], [0.5 * k as f64]));
        }
        assert_eq!(rx.recv(&mut x, &mut u), None);
        // Wrong lengths are dropped, not sent.
        assert!(!tx.send(9, &[1.0], &[1.0]));
        assert_eq!(tx.counters(), (3, 3));
        // The ring wraps around.
        for k in 10..20u64 {
            assert!(tx.send(k, &[1.0, 2.0], &[3.0]));
            assert_eq!(rx.recv(&mut x, &mut u), Some(k));
        }
    }

    #[test]
    fn the_receiver_sees_only_the_newest_whole_set() {
        let (mut tx, mut rx) = weights_channel(4);
        assert!(rx.poll().is_none());
        assert_eq!(tx.publish(&[1.0, 2.0, 3.0, 4.0]).unwrap(), 1);
        assert_eq!(tx.publish(&[5.0, 6.0, 7.0, 8.0]).unwrap(), 2);
        let set = rx.poll().unwrap();
        assert_eq!((set.version, set.flat.as_slice()), (2, &[5.0, 6.0, 7.0, 8.0][..]));
        assert!(set.is_intact());
        assert!(tx.publish(&[1.0]).is_err());
        assert_eq!(tx.published(), 2);
        assert_ne!(checksum(&[1.0, 2.0]), checksum(&[2.0, 1.0]));
    }
}
