//! Link the `drivesweep` executable position-dependent (non-PIE) on x86-64
//! Linux. As a PIE, this 40 MB binary spends half of a short command's
//! start-up applying some 60,000 relative relocations, copying every page
//! they touch: about 2.5 ms of every process, a few per cent of a 1000-run
//! sweep. The code stays position-independent; only the executable's final
//! link fixes its addresses (the cost is ASLR of the executable itself).
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let var = |name: &str| std::env::var(name).unwrap_or_default();
    if var("CARGO_CFG_TARGET_OS") == "linux" && var("CARGO_CFG_TARGET_ARCH") == "x86_64" {
        println!("cargo:rustc-link-arg-bins=-no-pie");
    }
}
