//! The plant's disturbances: `d1 ~ N(mean_d1, std_d1^2)`, `d2 ~ N(mean_d2, std_d2^2)`,
//! i.i.d. per step (the paper's plant has zero means; a non-zero mean is a plant the
//! MPC model does not know, e.g. a robot that runs slower than commanded).
//!
//! Draws come from a ChaCha20 generator (`rand_chacha`), whose output stream for a given
//! seed and stream number is fixed by its specification, so a seed names the same noise
//! sequence on every machine and version. The Gaussian transform is `rand_distr`'s
//! `Normal` (Ziggurat), whose values are pinned by `Cargo.lock` (it has changed between
//! minor versions in the past).
//!
//! Each step draws exactly one `(d1, d2)` pair, whatever the controller does, so runs of
//! different controllers with the same seed see the same noise (common random numbers).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha20Rng;
use rand_distr::Normal;

/// ChaCha stream number reserved for the plant's disturbances.
pub const PLANT_STREAM: u64 = 0;
/// ChaCha stream number reserved for exploration noise.
pub const EXPLORATION_STREAM: u64 = 1;

/// Means and standard deviations of the two disturbance components.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseLevels {
    /// Standard deviation of the speed disturbance `d1`.
    pub std_d1: f64,
    /// Standard deviation of the heading disturbance `d2`.
    pub std_d2: f64,
    /// Mean of `d1`.
    pub mean_d1: f64,
    /// Mean of `d2`.
    pub mean_d2: f64,
}

impl NoiseLevels {
    /// Zero-mean disturbances with standard deviations `std_d1` and `std_d2`.
    pub fn zero_mean(std_d1: f64, std_d2: f64) -> Self {
        Self {
            std_d1,
            std_d2,
            mean_d1: 0.0,
            mean_d2: 0.0,
        }
    }
}

/// A seeded generator of i.i.d. Gaussian vectors with independent components.
#[derive(Debug, Clone)]
pub struct GaussianStream<const N: usize> {
    rng: ChaCha20Rng,
    std: [f64; N],
    mean: [f64; N],
}

impl<const N: usize> GaussianStream<N> {
    /// A zero-mean stream with standard deviations `std` (each finite and `>= 0`),
    /// seeded by `seed` on ChaCha stream `stream`.
    ///
    /// # Panics
    /// If a standard deviation is negative or not finite (validate configurations first).
    pub fn new(seed: u64, stream: u64, std: [f64; N]) -> Self {
        Self::with_mean(seed, stream, [0.0; N], std)
    }

    /// A stream with means `mean` (finite) and standard deviations `std` (finite,
    /// `>= 0`): draw `i` is `mean_i + std_i z` with `z` the unit normal of the zero-mean
    /// stream of the same seed, so changing a mean moves every draw by the same amount.
    ///
    /// # Panics
    /// If a mean is not finite or a standard deviation negative or not finite (validate
    /// configurations first).
    pub fn with_mean(seed: u64, stream: u64, mean: [f64; N], std: [f64; N]) -> Self {
        assert!(
            std.iter().all(|s| s.is_finite() && *s >= 0.0),
            "standard deviations must be finite and non-negative: {std:?}"
        );
        assert!(
            mean.iter().all(|m| m.is_finite()),
            "means must be finite: {mean:?}"
        );
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self { rng, std, mean }
    }

    /// The next draw.
    pub fn draw(&mut self) -> [f64; N] {
        let mut out = [0.0; N];
        for ((o, s), m) in out.iter_mut().zip(self.std).zip(self.mean) {
            // Unit normal, then scaled: a zero standard deviation still consumes a draw,
            // so the stream stays aligned across noise levels.
            let unit: f64 = self.rng.sample(Normal::new(0.0, 1.0).expect("unit normal"));
            *o = m + s * unit;
        }
        out
    }

    /// The generator's position in its ChaCha stream, in 32-bit words consumed since
    /// the seed (`rand_chacha`'s `get_word_pos`): with the seed and the stream number it
    /// is the whole state of the stream, e.g. for a checkpoint.
    pub fn word_pos(&self) -> u128 {
        self.rng.get_word_pos()
    }

    /// Moves the generator to `word_pos` (a value of [`GaussianStream::word_pos`]), so
    /// that the next draws are those that followed it.
    pub fn set_word_pos(&mut self, word_pos: u128) {
        self.rng.set_word_pos(word_pos);
    }
}

/// The plant's disturbance stream, `(d1, d2)` per step.
pub type DisturbanceStream = GaussianStream<2>;

impl DisturbanceStream {
    /// The plant's stream for `seed`.
    pub fn plant(seed: u64, levels: NoiseLevels) -> Self {
        Self::with_mean(
            seed,
            PLANT_STREAM,
            [levels.mean_d1, levels.mean_d2],
            [levels.std_d1, levels.std_d2],
        )
    }
}
