//! Small helpers that every layer may use (internal).

/// A copy of `v` with at least its capacity, so that a clone of a warmed-up tracker (or
/// workspace) stays allocation free.
pub(crate) fn clone_with_capacity<T: Clone>(v: &Vec<T>) -> Vec<T> {
    let mut out = Vec::with_capacity(v.capacity());
    out.extend_from_slice(v);
    out
}
