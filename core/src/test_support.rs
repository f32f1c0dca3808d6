//! Helpers shared by the unit tests.

/// The larger of two errors, a NaN error counting as infinite (`f32::max` would drop it): fold
/// errors with it so that a NaN output fails a bound instead of passing it.
pub(crate) fn nan_is_infinite_max(worst: f32, error: f32) -> f32 {
    if error.is_nan() { f32::INFINITY } else { worst.max(error) }
}

/// The largest `|a − b|` over two sequences taken in step, a NaN counting as infinite.
pub(crate) fn max_difference<'a>(a: impl IntoIterator<Item = &'a f32>, b: impl IntoIterator<Item = &'a f32>) -> f32 {
    a.into_iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, nan_is_infinite_max)
}
