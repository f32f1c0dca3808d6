//! Puts the STM32F405's `memory.x` on the linker path and selects the linker scripts. The weight
//! tables come from the `intentmotion` dependency, whose own build script generates them.

include!("../link.rs");

fn main() -> std::io::Result<()> {
    link_with_memory_x(include_bytes!("memory.x"))
}
