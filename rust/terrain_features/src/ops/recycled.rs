//! Buffers for maps whose every value a kernel writes (the outputs of convolutions and MBConv
//! blocks), handed back when such a map is done with and taken again for the next frame's.
//! A fresh `vec![0.0; n]` is zeroed first, and with freed memory kept in the process
//! (`terrain_core::allocator`) that is a memset of every layer's output: ~20 MB a 640×480 frame,
//! written again at once by the kernel. A taken buffer holds whatever its last map held;
//! only maps whose kernels overwrite every value may take one.

use std::sync::Mutex;

/// Buffers kept at most: a frame's stem and blocks need about a dozen.
const KEEP: usize = 16;

static POOL: Mutex<Vec<Vec<f32>>> = Mutex::new(Vec::new());

/// A buffer of `len` values, each one to be written by the caller: the smallest kept one that
/// holds `len`, else a new one.
pub(crate) fn take(len: usize) -> Vec<f32> {
    let kept = {
        let mut pool = POOL.lock().unwrap_or_else(|e| e.into_inner());
        let best = pool.iter().enumerate().filter(|(_, b)| b.capacity() >= len).min_by_key(|(_, b)| b.capacity());
        best.map(|(i, _)| i).map(|i| pool.swap_remove(i))
    };
    match kept {
        Some(mut b) => {
            // Longer: cut (nothing moves). Shorter: its capacity suffices; the tail is zeroed.
            b.resize(len, 0.0);
            b
        }
        None => vec![0.0; len],
    }
}

/// Keeps `buffer` for a later [`take`] (dropped when enough are kept).
pub(crate) fn give(buffer: Vec<f32>) {
    let mut pool = POOL.lock().unwrap_or_else(|e| e.into_inner());
    if pool.len() < KEEP && buffer.capacity() > 0 {
        pool.push(buffer);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_given_buffer_comes_back_at_the_length_asked() {
        // Other tests share the pool: ask for sizes only this test uses.
        let len = 1_234_567;
        let mut b = take(len);
        assert_eq!(b.len(), len);
        b.iter_mut().for_each(|v| *v = 7.0);
        let at = b.as_ptr();
        give(b);
        // A shorter request is served from the kept buffer, cut to length, not a new one.
        let again = take(len - 1000);
        assert_eq!((again.len(), again.as_ptr()), (len - 1000, at));
        give(again);
        let grown = take(len);
        assert_eq!(grown.len(), len);
        assert!(grown[len - 1000..].iter().all(|&v| v == 0.0), "a grown tail is zeroed");
        give(grown);
    }
}
