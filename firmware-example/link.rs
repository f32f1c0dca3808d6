// Shared by the build scripts of the firmware crates (`include!`d by `build.rs` and by
// `stm32f405/build.rs`), which differ only in their memory map.

/// Puts a `memory.x` with the given contents on the linker path and links with cortex-m-rt's
/// `link.x`, which reads it.
fn link_with_memory_x(memory_x: &[u8]) -> std::io::Result<()> {
    let out = std::path::PathBuf::from(std::env::var_os("OUT_DIR").ok_or(std::io::ErrorKind::NotFound)?);
    std::fs::write(out.join("memory.x"), memory_x)?;
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rustc-link-arg=-Tlink.x");
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
    Ok(())
}
