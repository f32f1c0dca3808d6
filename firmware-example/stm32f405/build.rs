//! Puts the STM32F405's `memory.x` on the linker path and selects the linker scripts (defmt's
//! `defmt.x` too with the `defmt` feature). The weight tables come from the `intentmotion`
//! dependency, whose own build script generates them.

include!("../link.rs");

fn main() -> std::io::Result<()> {
    link_with_memory_x(include_bytes!("memory.x"))?;
    if std::env::var_os("CARGO_FEATURE_DEFMT").is_some() {
        println!("cargo:rustc-link-arg=-Tdefmt.x");
    }
    Ok(())
}
