//! Writes the orthonormal DCT-II matrix of size `FRAMES_IN` to `$OUT_DIR/dct_table.rs`.
//!
//! The coefficients are computed in f64 and rounded once to f32, so the tables are the
//! correctly rounded values of `w_k cos(pi (n + 1/2) k / N)` (no const-fn trigonometry exists).

use std::fmt::Write as _;

const N: usize = 50;

fn main() {
    let mut src = String::from(
        "/// Orthonormal DCT-II: `DCT[k][n] = w_k cos(pi (n + 1/2) k / N)`, `w_0 = sqrt(1/N)`, `w_k = sqrt(2/N)`.\n",
    );
    src.push_str("pub static DCT: [[f32; FRAMES_IN]; FRAMES_IN] = [\n");
    for k in 0..N {
        src.push_str("    [");
        for n in 0..N {
            let w = if k == 0 { (1.0 / N as f64).sqrt() } else { (2.0 / N as f64).sqrt() };
            let c = w * (std::f64::consts::PI * (n as f64 + 0.5) * k as f64 / N as f64).cos();
            let _ = write!(src, "{:?}, ", c as f32);
        }
        src.push_str("],\n");
    }
    src.push_str("];\n");
    let out = std::path::PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    std::fs::write(out.join("dct_table.rs"), src).expect("OUT_DIR is writable");
    println!("cargo:rerun-if-changed=build.rs");
}
