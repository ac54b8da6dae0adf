//! Columns as little-endian bytes, copied whole (a `memcpy` on a little-endian machine,
//! every value's bytes reversed on a big-endian one): the binary format's payloads, a
//! CSV part handed between the explorer's workers, and the explorer's transfer encoding.

/// Appends `v` to `out` as little-endian bytes.
pub fn put<T: bytemuck::Pod>(out: &mut Vec<u8>, v: &[T]) {
    let at = out.len();
    out.extend_from_slice(bytemuck::cast_slice(v));
    #[cfg(target_endian = "big")]
    for e in out[at..].chunks_exact_mut(std::mem::size_of::<T>()) {
        e.reverse();
    }
    let _ = at;
}

/// Appends to `to` the values whose little-endian bytes `bytes` holds (whole values only:
/// a trailing part of one is left).
pub fn take<T: bytemuck::Pod>(to: &mut Vec<T>, bytes: &[u8]) {
    let size = std::mem::size_of::<T>();
    let n = bytes.len() / size;
    let at = to.len();
    to.resize(at + n, T::zeroed());
    let dst: &mut [u8] = bytemuck::cast_slice_mut(&mut to[at..]);
    dst.copy_from_slice(&bytes[..n * size]);
    #[cfg(target_endian = "big")]
    for e in dst.chunks_exact_mut(size) {
        e.reverse();
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn values_go_out_and_come_back_in_little_endian_order() {
        let mut out = vec![9u8];
        super::put(&mut out, &[1.5f64, -0.0]);
        super::put(&mut out, &[0x0102u16]);
        let mut want = vec![9u8];
        want.extend_from_slice(&1.5f64.to_le_bytes());
        want.extend_from_slice(&(-0.0f64).to_le_bytes());
        want.extend_from_slice(&[0x02, 0x01]);
        assert_eq!(out, want);
        let mut back = vec![7.0f64];
        super::take(&mut back, &out[1..18]);
        assert_eq!(
            back.len(),
            3,
            "one value kept, two whole ones read, a byte left"
        );
        assert_eq!((back[1], back[2].to_bits()), (1.5, (-0.0f64).to_bits()));
        let mut u = Vec::new();
        super::take::<u16>(&mut u, &out[17..]);
        assert_eq!(u, [0x0102]);
    }
}
