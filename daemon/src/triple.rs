//! A wait-free single-producer single-consumer "latest value" channel (triple buffer).
//!
//! The writer never waits for the reader and the reader never waits for the writer:
//! each owns one of three slots, and the third is exchanged with one atomic swap. This is
//! how the supervisor hands set-points to the real-time thread and how the real-time
//! thread hands its status back, with no lock and no allocation after [`channel`].

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;

const INDEX: u8 = 0b011;
const FRESH: u8 = 0b100;

struct Shared<T> {
    slots: [UnsafeCell<T>; 3],
    /// Index of the slot in the middle, plus [`FRESH`] when the writer put it there after
    /// the reader last took one.
    middle: AtomicU8,
}

// SAFETY: each slot is accessed by at most one side at a time: the writer only touches
// `back`, the reader only `front`, and ownership of the middle slot passes through the
// atomic swap with acquire-release ordering. T: Send suffices to move values across.
unsafe impl<T: Send> Sync for Shared<T> {}

/// Writing half.
pub struct Writer<T> {
    shared: Arc<Shared<T>>,
    back: u8,
}

/// Reading half.
pub struct Reader<T> {
    shared: Arc<Shared<T>>,
    front: u8,
}

impl<T> std::fmt::Debug for Writer<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("triple::Writer").finish_non_exhaustive()
    }
}

impl<T> std::fmt::Debug for Reader<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("triple::Reader").finish_non_exhaustive()
    }
}

/// A channel whose three slots start as `initial`. Allocates once, here.
pub fn channel<T: Copy + Send>(initial: T) -> (Writer<T>, Reader<T>) {
    let shared = Arc::new(Shared {
        slots: [UnsafeCell::new(initial), UnsafeCell::new(initial), UnsafeCell::new(initial)],
        middle: AtomicU8::new(1),
    });
    (Writer { shared: shared.clone(), back: 0 }, Reader { shared, front: 2 })
}

impl<T: Copy> Writer<T> {
    /// Publishes `value`, replacing any value the reader has not taken yet. Wait-free.
    pub fn write(&mut self, value: T) {
        // SAFETY: `back` is owned by the writer alone (see `Shared`).
        unsafe { *self.shared.slots[self.back as usize].get() = value };
        let previous = self.shared.middle.swap(self.back | FRESH, Ordering::AcqRel);
        self.back = previous & INDEX;
    }
}

impl<T: Copy> Reader<T> {
    /// The newest value if one arrived since the last call, else `None`. Wait-free.
    pub fn take_fresh(&mut self) -> Option<T> {
        if self.shared.middle.load(Ordering::Acquire) & FRESH == 0 {
            return None;
        }
        let previous = self.shared.middle.swap(self.front, Ordering::AcqRel);
        self.front = previous & INDEX;
        // SAFETY: `front` is now owned by the reader alone.
        Some(unsafe { *self.shared.slots[self.front as usize].get() })
    }

    /// The newest value, fresh or not. Wait-free.
    pub fn latest(&mut self) -> T {
        let _ = self.take_fresh();
        // SAFETY: `front` is owned by the reader alone.
        unsafe { *self.shared.slots[self.front as usize].get() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reader_sees_only_the_newest_value_once() {
        let (mut w, mut r) = channel(0u64);
        assert_eq!(r.take_fresh(), None);
        w.write(1);
        w.write(2);
        assert_eq!(r.take_fresh(), Some(2));
        assert_eq!(r.take_fresh(), None);
        assert_eq!(r.latest(), 2);
        w.write(3);
        assert_eq!(r.latest(), 3);
    }

    #[test]
    fn concurrent_writes_are_never_torn_and_never_go_back() {
        // Each value is (k, k·3): a torn read would break the relation.
        let (mut w, mut r) = channel((0u64, 0u64));
        let writer = std::thread::spawn(move || {
            for k in 1..=200_000u64 {
                w.write((k, k * 3));
            }
        });
        let mut last = 0;
        while last < 200_000 {
            if let Some((k, k3)) = r.take_fresh() {
                assert_eq!(k3, k * 3, "torn value");
                assert!(k > last, "went back from {last} to {k}");
                last = k;
            }
        }
        writer.join().expect("writer thread");
    }
}
