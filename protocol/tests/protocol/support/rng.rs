//! xorshift64*: a fixed, dependency-free pseudo-random sequence for the fuzz tests (the same
//! everywhere, so that a run is deterministic). Shared by the protocol's and the recorder's
//! fuzz tests (`#[path]`).

/// The generator's state.
pub struct Rng(pub u64);

impl Rng {
    /// The next value.
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// A value below `n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}
