//! Sets `cfg(intentmotion_dsp)` when the target has the Armv7E-M DSP extension (Cortex-M4, M7,
//! M33 with DSP: `thumbv7em-*`, `thumbv8m.main-*`), and `cfg(intentmotion_fpu)` when it also has
//! a single-precision FPU (`*-eabihf`). Stable Rust has no `target_feature = "dsp"` cfg for Arm.
fn main() {
    println!("cargo::rustc-check-cfg=cfg(intentmotion_dsp)");
    println!("cargo::rustc-check-cfg=cfg(intentmotion_fpu)");
    println!("cargo::rerun-if-env-changed=TARGET");
    let target = std::env::var("TARGET").unwrap_or_default();
    let dsp = target.starts_with("thumbv7em-") || target.starts_with("thumbv8m.main-");
    if dsp {
        println!("cargo::rustc-cfg=intentmotion_dsp");
        if target.ends_with("eabihf") {
            println!("cargo::rustc-cfg=intentmotion_fpu");
        }
    }
}
