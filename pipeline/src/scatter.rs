//! Scattered writes from parallel kernels.
//!
//! A wavefront stage runs over a queue of path indices and writes each path's element of
//! a column. The indices of a queue are unique by construction (a queue is a filtered
//! permutation of the pool), so parallel writes never alias; `Scatter` states that contract
//! once instead of every kernel re-deriving it.

use std::marker::PhantomData;

pub struct Scatter<'a, T> {
    ptr: *mut T,
    len: usize,
    _borrow: PhantomData<&'a mut [T]>,
}

// SAFETY: a Scatter only hands out element access through the unsafe methods below, whose
// contract (distinct indices across threads) makes concurrent use race-free.
unsafe impl<T: Send> Send for Scatter<'_, T> {}
unsafe impl<T: Send> Sync for Scatter<'_, T> {}

impl<'a, T> Scatter<'a, T> {
    pub fn new(slice: &'a mut [T]) -> Self {
        Scatter {
            ptr: slice.as_mut_ptr(),
            len: slice.len(),
            _borrow: PhantomData,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Write element `i`.
    ///
    /// # Safety
    /// No other thread may access element `i` while this call runs (queue indices are unique).
    #[inline]
    pub unsafe fn set(&self, i: usize, v: T) {
        assert!(
            i < self.len,
            "scatter index {i} out of bounds ({})",
            self.len
        );
        unsafe { self.ptr.add(i).write(v) }
    }

    /// Mutable access to element `i`.
    ///
    /// # Safety
    /// As for [`Scatter::set`]: element `i` belongs to the calling thread for the borrow.
    #[inline]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn get_mut(&self, i: usize) -> &mut T {
        assert!(
            i < self.len,
            "scatter index {i} out of bounds ({})",
            self.len
        );
        unsafe { &mut *self.ptr.add(i) }
    }
}
