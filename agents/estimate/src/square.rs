//! [`Square`]: an n × n f64 matrix whose memory the kernel may back with 2 MiB pages.
//!
//! The spectral GP's m × m matrices are 54 MB at the default basis; touching a fresh one
//! page by page costs 13,000 page faults, about 50 ms on the machines this runs on, as
//! much as a tenth of a build from scratch. Asking for transparent huge pages
//! (`madvise(MADV_HUGEPAGE)`, Linux; elsewhere a no-op) makes it 27 faults. A memory hint,
//! not I/O: the contents and every result are the same either way.

use faer::{MatMut, MatRef};

/// 2 MiB in f64s.
const HUGE: usize = (2 << 20) / 8;

pub(crate) struct Square {
    buf: Vec<f64>,
    offset: usize,
    n: usize,
}

impl Square {
    /// Zeros (the memory is not touched until used).
    pub(crate) fn zeros(n: usize) -> Self {
        let len = n * n;
        // calloc'd (mmap'd, untouched) with room to start on a 2 MiB boundary.
        let buf = vec![0.0f64; len + HUGE];
        let addr = buf.as_ptr() as usize;
        let offset = ((addr.next_multiple_of(HUGE * 8)) - addr) / 8;
        #[cfg(target_os = "linux")]
        if len >= HUGE {
            // SAFETY: the range lies inside `buf`'s allocation; the advice changes how
            // pages are backed, not their contents.
            unsafe {
                libc::madvise(
                    buf.as_ptr().add(offset) as *mut libc::c_void,
                    (len / HUGE) * HUGE * 8,
                    libc::MADV_HUGEPAGE,
                );
            }
        }
        Self { buf, offset, n }
    }

    pub(crate) fn as_ref(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.buf[self.offset..self.offset + self.n * self.n], self.n, self.n)
    }

    pub(crate) fn as_mut(&mut self) -> MatMut<'_, f64> {
        MatMut::from_column_major_slice_mut(
            &mut self.buf[self.offset..self.offset + self.n * self.n],
            self.n,
            self.n,
        )
    }
}

impl Clone for Square {
    fn clone(&self) -> Self {
        let mut s = Square::zeros(self.n);
        s.as_mut().copy_from(self.as_ref());
        s
    }
}
