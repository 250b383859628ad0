//! The read-only arrays every step streams through (scaled encoders, biases, merged decoders of
//! all ensembles), in one allocation on transparent huge pages where Linux offers them.
//!
//! Why: a step touches every ensemble's arrays once; for the paper CPG (38 × 2000 neurons) on
//! 4 KiB pages these are ~1400 pages per step, most of a common core's second-level TLB next
//! to the rest of the step's data. In one 2 MiB-aligned region advised `MADV_HUGEPAGE` they take
//! a few TLB entries. The region is a fresh anonymous mapping: memory reused from the heap is
//! already backed by small pages, and advice does not change those. Without THP (or off Linux,
//! or below 2 MiB) the arrays are an ordinary `Vec` with the same contents.

use std::ops::Range;

/// Append-only storage of `f64` with a capacity fixed at creation.
pub(crate) struct HotArrays<T = f64> {
    storage: Storage<T>,
    len: usize,
    capacity: usize,
}

enum Storage<T> {
    Heap(Vec<T>),
    /// An anonymous mapping of `map_len` bytes at `map`; the values start at the first 2 MiB
    /// boundary inside it, `data`.
    #[cfg(target_os = "linux")]
    Mapped {
        map: *mut libc::c_void,
        map_len: usize,
        data: *mut T,
    },
}

// SAFETY: the mapping is owned by the `HotArrays` alone (like a `Vec`'s buffer); shared access
// is read-only, writes need `&mut self`.
unsafe impl<T: Send> Send for HotArrays<T> {}
// SAFETY: as above.
unsafe impl<T: Sync> Sync for HotArrays<T> {}

#[cfg(target_os = "linux")]
const HUGE_PAGE: usize = 2 << 20;

impl<T: Copy> HotArrays<T> {
    /// Room for `capacity` values.
    pub(crate) fn with_capacity(capacity: usize) -> HotArrays<T> {
        #[cfg(target_os = "linux")]
        if let Some(storage) = Self::map(capacity) {
            return HotArrays {
                storage,
                len: 0,
                capacity,
            };
        }
        HotArrays {
            storage: Storage::Heap(Vec::with_capacity(capacity)),
            len: 0,
            capacity,
        }
    }

    #[cfg(target_os = "linux")]
    fn map(capacity: usize) -> Option<Storage<T>> {
        let bytes = capacity.checked_mul(std::mem::size_of::<T>())?;
        if bytes < HUGE_PAGE {
            return None;
        }
        let map_len = bytes.next_multiple_of(HUGE_PAGE).checked_add(HUGE_PAGE)?;
        // SAFETY: a fresh private anonymous mapping; no existing memory is affected
        let map = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                map_len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            )
        };
        if map == libc::MAP_FAILED {
            return None;
        }
        let offset = (map as usize).next_multiple_of(HUGE_PAGE) - map as usize;
        // SAFETY: offset < HUGE_PAGE and offset + bytes <= map_len, inside the mapping
        let data = unsafe { map.cast::<u8>().add(offset) };
        // SAFETY: advice on our own, untouched mapping; it changes the backing, not the
        // contents. The result is ignored: without THP the advice has no effect.
        unsafe {
            libc::madvise(
                data.cast(),
                bytes.next_multiple_of(HUGE_PAGE),
                libc::MADV_HUGEPAGE,
            );
        }
        Some(Storage::Mapped {
            map,
            map_len,
            data: data.cast(),
        })
    }

    /// Appends `x`; returns where it went. Panics beyond the capacity (an internal error).
    pub(crate) fn push(&mut self, x: &[T]) -> Range<usize> {
        let start = self.len;
        assert!(
            start + x.len() <= self.capacity,
            "hot arrays: capacity exceeded"
        );
        match &mut self.storage {
            Storage::Heap(v) => v.extend_from_slice(x),
            #[cfg(target_os = "linux")]
            // SAFETY: start + x.len() <= capacity values fit in the mapping after `data`
            Storage::Mapped { data, .. } => unsafe {
                std::ptr::copy_nonoverlapping(x.as_ptr(), data.add(start), x.len());
            },
        }
        self.len += x.len();
        start..self.len
    }

    /// Everything appended so far.
    pub(crate) fn as_slice(&self) -> &[T] {
        match &self.storage {
            Storage::Heap(v) => v,
            #[cfg(target_os = "linux")]
            // SAFETY: the first `len` values were written by `push`; the mapping lives as long
            // as `self`
            Storage::Mapped { data, .. } => unsafe { std::slice::from_raw_parts(*data, self.len) },
        }
    }

    /// True when the values are in their own (huge-page-advised) mapping.
    #[cfg(test)]
    fn is_mapped(&self) -> bool {
        !matches!(self.storage, Storage::Heap(_))
    }
}

impl<T> Drop for HotArrays<T> {
    fn drop(&mut self) {
        #[cfg(target_os = "linux")]
        if let Storage::Mapped { map, map_len, .. } = self.storage {
            // SAFETY: the mapping made in `map`, unmapped once; nothing borrows it any more
            unsafe {
                libc::munmap(map, map_len);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::HotArrays;

    #[test]
    fn values_come_back_where_they_were_put_small_and_mapped() {
        for cap in [0usize, 1, 1000, 3 << 20] {
            let mut h = HotArrays::with_capacity(cap);
            #[cfg(target_os = "linux")]
            assert_eq!(h.is_mapped(), cap >= 1 << 18, "capacity {cap}");
            let a: Vec<f64> = (0..cap / 3).map(|i| i as f64 * 0.5).collect();
            let b: Vec<f64> = (0..cap - cap / 3).map(|i| -(i as f64)).collect();
            let ra = h.push(&a);
            let rb = h.push(&b);
            assert_eq!((ra.clone(), rb.clone()), (0..a.len(), a.len()..cap));
            assert_eq!(&h.as_slice()[ra], &a[..]);
            assert_eq!(&h.as_slice()[rb], &b[..]);
        }
    }

    #[test]
    #[should_panic(expected = "capacity exceeded")]
    fn pushing_past_the_capacity_is_an_internal_error() {
        let mut h = HotArrays::with_capacity(2);
        h.push(&[1.0, 2.0, 3.0]);
    }
}
