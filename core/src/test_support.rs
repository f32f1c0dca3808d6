//! Helpers shared by the unit tests.

/// The larger of two errors, a NaN error counting as infinite (`f32::max` would drop it): fold
/// errors with it so that a NaN output fails a bound instead of passing it.
pub(crate) fn nan_is_infinite_max(worst: f32, error: f32) -> f32 {
    if error.is_nan() { f32::INFINITY } else { worst.max(error) }
}
