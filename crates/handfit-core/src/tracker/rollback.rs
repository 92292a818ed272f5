//! Steps as transactions: a predict, truncate, update, advance, step or reset (and the
//! `*_with` variants) that fails leaves the tracker exactly as it was before the call.
//!
//! Before such an operation the tracker copies its state — every hypothesis (means,
//! covariances, weights, the latest step's diagnostics), the next hypothesis id, the frame
//! counter, the latest events and observation — into a [`Snapshot`] whose buffers are kept
//! from call to call, so that saving allocates nothing once the snapshot holds as many
//! hypotheses as the tracker (after the first frame with one hypothesis). On an error the
//! copy is put back. The scratch memory (linearisation point, workspaces) is not saved:
//! every operation overwrites it before reading it.

use super::{copy_observation, Hypothesis, HypothesisEvent, Tracker};
use crate::error::Result;
use crate::observation::Observation;

/// The tracker's observable state before the running operation.
#[derive(Debug, Default)]
pub(crate) struct Snapshot {
    /// Hypothesis buffers; the first `len` hold the saved hypotheses, the rest are kept for
    /// reuse.
    hyps: Vec<Hypothesis>,
    len: usize,
    next_id: u64,
    frame: usize,
    events: Vec<HypothesisEvent>,
    last_obs: Observation,
}

impl Clone for Snapshot {
    fn clone(&self) -> Self {
        use crate::util::clone_with_capacity as keep;
        let mut last_obs = self.last_obs.clone();
        last_obs.joints = keep(&self.last_obs.joints);
        last_obs.axes = keep(&self.last_obs.axes);
        Snapshot {
            hyps: keep(&self.hyps),
            len: self.len,
            next_id: self.next_id,
            frame: self.frame,
            events: keep(&self.events),
            last_obs,
        }
    }
}

impl Tracker {
    /// Runs `body` as a transaction: if it returns an error, the tracker's observable state
    /// is restored to what it was before the call. Transactions do not nest: every public
    /// operation opens one and calls only the `*_inner` / `*_in_place` bodies of others.
    pub(super) fn transaction<T>(&mut self, body: impl FnOnce(&mut Tracker) -> Result<T>) -> Result<T> {
        self.save();
        let out = body(self);
        if out.is_err() {
            self.restore();
        }
        out
    }

    /// Copies the observable state into the snapshot's buffers.
    fn save(&mut self) {
        let s = &mut self.saved;
        for (i, h) in self.hyps.iter().enumerate() {
            match s.hyps.get_mut(i) {
                Some(buf) => buf.assign_from(h),
                None => s.hyps.push(h.clone()),
            }
        }
        s.len = self.hyps.len();
        s.next_id = self.next_id;
        s.frame = self.frame;
        s.events.clone_from(&self.events);
        copy_observation(&mut s.last_obs, &self.last_obs);
    }

    /// Puts the snapshot back (hypothesis buffers moved between the live list and the
    /// spare ones as the count requires).
    fn restore(&mut self) {
        let s = &self.saved;
        while self.hyps.len() > s.len {
            if let Some(h) = self.hyps.pop() {
                self.spare.push(h);
            }
        }
        while self.hyps.len() < s.len {
            let h = self.spare.pop().unwrap_or_else(|| s.hyps[self.hyps.len()].clone());
            self.hyps.push(h);
        }
        for (h, saved) in self.hyps.iter_mut().zip(&s.hyps) {
            h.assign_from(saved);
        }
        self.next_id = s.next_id;
        self.frame = s.frame;
        self.events.clone_from(&s.events);
        copy_observation(&mut self.last_obs, &s.last_obs);
    }
}
