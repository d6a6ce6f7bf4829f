//! Maps keyed by vehicle key, for the per-cycle look-ups of the real-time path (the
//! supervisor's list, the set policy's observation). The standard map's SipHash guards
//! against keys chosen to collide, which costs about 20 ns a look-up; vehicle keys are the
//! roadside unit's own numbering, so a cheap mixing of the key's bits is enough. Only
//! look-ups and `retain` use these maps: nothing depends on their iteration order.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A map from vehicle key to `V` with [`KeyHasher`].
pub type KeyMap<V> = HashMap<usize, V, BuildHasherDefault<KeyHasher>>;

/// Hashes one integer key by a 64-bit finaliser (every input bit reaches every output bit,
/// so keys that differ only in their high bits still spread over the buckets).
#[derive(Debug, Clone, Copy, Default)]
pub struct KeyHasher {
    state: u64,
}

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn write(&mut self, bytes: &[u8]) {
        // Not reached for integer keys; kept correct for any other use.
        for &b in bytes {
            self.state =
                (self.state.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        }
    }

    fn write_usize(&mut self, key: usize) {
        self.state = self
            .state
            .wrapping_add(key as u64)
            .wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }

    fn write_u64(&mut self, key: u64) {
        self.state = self
            .state
            .wrapping_add(key)
            .wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::hash::BuildHasher;

    #[test]
    fn keys_differing_in_any_bits_spread_over_the_low_bits() {
        // Keys a power of two apart (only high bits differ) must not share their low bits.
        let build = BuildHasherDefault::<KeyHasher>::default();
        let low: std::collections::HashSet<u64> = (0..64)
            .map(|b| build.hash_one(1usize << b) & 0xff)
            .collect();
        assert!(low.len() > 40, "{} distinct of 64", low.len());
    }

    #[test]
    fn the_map_finds_what_it_holds() {
        let mut m: KeyMap<usize> = KeyMap::default();
        for k in 0..1000 {
            m.insert(k * 7919, k);
        }
        m.retain(|_, v| *v % 2 == 0);
        assert_eq!(m.len(), 500);
        assert_eq!(m.get(&(10 * 7919)), Some(&10));
        assert_eq!(m.get(&(11 * 7919)), None);
    }
}
