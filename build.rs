//! How the `drivesweep` executable is linked on x86-64 Linux (glibc).
//!
//! - Static, where glibc's static libraries are installed: the linker
//!   cargo runs for this target (`.cargo/config.toml`) is
//!   `assets/static-link.sh`, which says why and how.
//! - Position-dependent (non-PIE). As a PIE, this 40 MB binary spends half
//!   of a short command's start-up applying some 60,000 relative
//!   relocations, copying every page they touch: about 2.5 ms of every
//!   process, a few per cent of a 1000-run sweep. The code stays
//!   position-independent; only the executable's final link fixes its
//!   addresses (the cost is ASLR of the executable itself).
//! - The functions that a sweep executes laid out together, in the order
//!   of `assets/link-order.txt` (lld's `--symbol-ordering-file`). They are
//!   1.8 MB of 20 MB of text; scattered, a 1000-run sweep mapped 9 MB of
//!   text a page fault at a time and unmapped it all again at exit.
//!   `benches/link-order.sh` explains and regenerates the file. Only with
//!   the linker rustc uses by default there since 1.90, its own lld: the
//!   system's GNU ld does not know the option.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=assets/link-order.txt");
    println!("cargo:rerun-if-env-changed=CARGO_ENCODED_RUSTFLAGS");
    let var = |name: &str| std::env::var(name).unwrap_or_default();
    if var("CARGO_CFG_TARGET_OS") != "linux" || var("CARGO_CFG_TARGET_ARCH") != "x86_64" {
        return;
    }
    println!("cargo:rustc-link-arg-bins=-no-pie");
    if var("CARGO_CFG_TARGET_ENV") != "gnu" {
        return;
    }
    // A linker or linker flavour of the user's own may not be lld. The
    // project's own (static-link.sh) runs the C compiler as rustc would.
    let flags = var("CARGO_ENCODED_RUSTFLAGS");
    let flags_pick_linker = ["linker", "link-self-contained", "fuse-ld"]
        .iter()
        .any(|f| flags.contains(f));
    let configured = std::env::var_os("RUSTC_LINKER");
    let ours = configured
        .as_ref()
        .is_some_and(|l| std::path::Path::new(l).ends_with("assets/static-link.sh"));
    let own_linker = flags_pick_linker || (configured.is_some() && !ours);
    if ours && !flags_pick_linker {
        // For the test that checks the executable is static (tests/cli.rs).
        println!("cargo:rustc-env=DRIVESWEEP_STATIC_LINK=1");
    }
    if own_linker || !rustc_links_with_lld() {
        return;
    }
    let order = std::path::Path::new(&var("CARGO_MANIFEST_DIR")).join("assets/link-order.txt");
    if order.exists() {
        println!(
            "cargo:rustc-link-arg-bins=-Wl,--symbol-ordering-file={}",
            order.display()
        );
        // Names of functions since renamed or removed are skipped quietly.
        println!("cargo:rustc-link-arg-bins=-Wl,--no-warn-symbol-ordering");
        // For the test that checks the layout (tests/cli.rs).
        println!("cargo:rustc-env=DRIVESWEEP_LINK_ORDER=1");
    }
}

/// rustc 1.90 and later link x86_64-unknown-linux-gnu with their own lld.
fn rustc_links_with_lld() -> bool {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let Ok(out) = std::process::Command::new(rustc).arg("--version").output() else {
        return false;
    };
    // "rustc 1.95.0 (59807616e 2026-04-14)"
    let text = String::from_utf8_lossy(&out.stdout);
    let mut version = text
        .split_whitespace()
        .nth(1)
        .unwrap_or("")
        .split(['.', '-'])
        .map(|p| p.parse::<u32>().unwrap_or(0));
    let (major, minor) = (version.next().unwrap_or(0), version.next().unwrap_or(0));
    (major, minor) >= (1, 90)
}
