//! Deterministic pseudo-random numbers for the sensor noise and fault injection.
//!
//! The plant does not use the `rand` crate on purpose: its algorithms and seeding may change
//! between versions, and the determinism contract (`DESIGN.md`, "Two clocks": the same seed gives
//! the same run, bit for bit) must not depend on a dependency update. This module implements
//! xoshiro256\*\* (Blackman & Vigna, 2018) seeded through splitmix64, and Gaussian samples with
//! the Box–Muller transform.
//!
//! Every sensor draws from its own stream ([`Rng::stream`]), so the number of draws one sensor
//! makes (e.g. a radar scan with more objects) never shifts the noise of another.

/// splitmix64: expands one 64-bit seed into a well-mixed sequence (used for seeding only).
#[derive(Debug, Clone, Copy)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator starting at `seed`.
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64-bit output.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// Stream numbers of the plant's noise sources (one independent generator each).
pub mod streams {
    /// GPS position and heading noise.
    pub const GPS: u64 = 1;
    /// Wheel-speed noise.
    pub const WHEEL: u64 = 2;
    /// IMU noise.
    pub const IMU: u64 = 3;
    /// Radar measurement noise.
    pub const RADAR: u64 = 4;
    /// Radar clutter (fault injection).
    pub const CLUTTER: u64 = 5;
    /// (measurement noise, clutter) of each radar of `SensorParams::radars` (front, rear, left,
    /// right); the front one keeps the streams it had before the other radars existed.
    pub const RADARS: [(u64, u64); 4] = [(RADAR, CLUTTER), (6, 7), (8, 9), (10, 11)];
}

/// xoshiro256\*\* generator with a cached second Box–Muller sample.
#[derive(Debug, Clone, Copy)]
pub struct Rng {
    s: [u64; 4],
    spare_normal: Option<f64>,
}

impl Rng {
    /// A generator seeded from `seed` through splitmix64.
    pub fn new(seed: u64) -> Self {
        let mut sm = SplitMix64::new(seed);
        let mut s = [0u64; 4];
        for w in &mut s {
            *w = sm.next_u64();
        }
        // splitmix64 cannot give four zero words in a row, but keep the invariant explicit.
        if s == [0; 4] {
            s[0] = 1;
        }
        Self {
            s,
            spare_normal: None,
        }
    }

    /// The generator of stream `stream` for the run seeded with `seed`: the seed and the stream
    /// number are mixed (splitmix64 of the seed, xor the stream number times an odd constant) so
    /// that streams of one seed and equal streams of neighbouring seeds are unrelated.
    pub fn stream(seed: u64, stream: u64) -> Self {
        let mixed = SplitMix64::new(seed).next_u64() ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        Self::new(mixed)
    }

    /// The next 64-bit output (xoshiro256\*\*).
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// A standard normal sample (Box–Muller; the second value of each pair is kept for the next
    /// call).
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        // u1 in (0, 1] so that ln(u1) is finite.
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * core::f64::consts::PI * u2).sin_cos();
        self.spare_normal = Some(r * s);
        r * c
    }

    /// A normal sample with standard deviation `std` (mean 0). `std == 0` returns exactly 0 and
    /// still advances the stream, so changing a noise level does not reorder other draws.
    pub fn normal(&mut self, std: f64) -> f64 {
        std * self.standard_normal()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro_matches_reference_vector() {
        // Reference: xoshiro256** from the state {1, 2, 3, 4} gives 11520, 0, 1509978240,
        // 1215971899390074240 (output of the authors' C code).
        let mut r = Rng {
            s: [1, 2, 3, 4],
            spare_normal: None,
        };
        assert_eq!(r.next_u64(), 11520);
        assert_eq!(r.next_u64(), 0);
        assert_eq!(r.next_u64(), 1509978240);
        assert_eq!(r.next_u64(), 1215971899390074240);
    }

    #[test]
    fn splitmix_matches_reference_vector() {
        // splitmix64 seeded with 1234567: first outputs of the reference implementation.
        let mut s = SplitMix64::new(1234567);
        assert_eq!(s.next_u64(), 6457827717110365317);
        assert_eq!(s.next_u64(), 3203168211198807973);
    }

    #[test]
    fn normal_moments_and_streams_differ() {
        let mut r = Rng::stream(7, streams::GPS);
        let n = 200_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let z = r.standard_normal();
            s1 += z;
            s2 += z * z;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
        let a = Rng::stream(7, streams::GPS).next_u64();
        let b = Rng::stream(7, streams::IMU).next_u64();
        let c = Rng::stream(8, streams::GPS).next_u64();
        assert!(a != b && a != c && b != c);
        assert_eq!(a, Rng::stream(7, streams::GPS).next_u64());
    }
}
