//! Running the binary with serial kernels (candle's and rayon's thread pools off).

use std::process::ExitCode;

/// The trainer parallelises over shards of a batch itself (`--threads`); candle's own CPU
/// parallelism (a spinning thread pool for elementwise ops, rayon for matmuls) is slower for
/// this model's small products and fights the shard threads. candle reads its thread counts
/// from the environment once, so the binary re-runs itself with `CANDLE_NUM_THREADS=1`,
/// `RAYON_NUM_THREADS=1` and mimalloc's purging off (`MIMALLOC_PURGE_DELAY=-1`: the loop frees
/// and re-allocates ~100 MB per iteration) unless `CANDLE_NUM_THREADS` is already set.
/// Returns the child's exit code, or `None` to run in this process.
pub fn rerun_with_serial_kernels() -> Option<ExitCode> {
    if std::env::var_os("CANDLE_NUM_THREADS").is_some() {
        return None;
    }
    let exe = std::env::current_exe().ok()?;
    let mut child = std::process::Command::new(exe);
    child.args(std::env::args_os().skip(1)).env("CANDLE_NUM_THREADS", "1").env("RAYON_NUM_THREADS", "1");
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        child.env("MIMALLOC_PURGE_DELAY", "-1");
    }
    let status = child.status().ok()?;
    Some(status.code().and_then(|c| u8::try_from(c).ok()).map_or(ExitCode::FAILURE, ExitCode::from))
}
