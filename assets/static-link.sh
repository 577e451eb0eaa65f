#!/usr/bin/env bash
# The linker cargo runs for x86_64-unknown-linux-gnu (.cargo/config.toml).
#
# It links the drivesweep executable statically against glibc (and the
# library's unit-test binary, which shares its name), and everything else
# (build scripts, proc-macros, the integration tests) exactly as rustc
# asked. A 1000-run sweep is a 10-20 ms process, and a dynamic one
# spends about 1 ms of it before `main` and at exit: the kernel maps and
# unmaps the loader and three libraries (libc, libm, libgcc_s), whose
# pages then fault in one by one. rustc can link statically itself
# (`-C target-feature=+crt-static`), but only through RUSTFLAGS, which
# cargo also hands to proc-macros, and those cannot be static.
#
# The rewrite is the difference between rustc's own dynamic and static
# link lines for this target: the system libraries are taken from their
# archives (libgcc_eh for libgcc_s's unwinder) and `-pie` becomes
# `-static`. Where the C compiler finds no archive of the C library or of the
# unwinder (a system without glibc's static libraries), the executable is
# linked as rustc asked.
set -euo pipefail

# Whether the C compiler finds the archives a static link needs. The test
# that checks the executable asks through `--can-link-static`, so that the
# choice is made here alone.
static_libraries_found() {
    local archive found
    for archive in libc.a libgcc_eh.a; do
        found="$(cc -print-file-name="$archive")"
        [ "${found#/}" != "$found" ] || return 1
    done
}
if [ "$#" -eq 1 ] && [ "$1" = "--can-link-static" ]; then
    static_libraries_found
    exit
fi

out=""
prev=""
for arg in "$@"; do
    [ "$prev" = "-o" ] && out="$arg"
    prev="$arg"
done
case "${out##*/}" in
    drivesweep-*) ;;
    *) exec cc "$@" ;;
esac
static_libraries_found || exec cc "$@"
args=()
for arg in "$@"; do
    case "$arg" in
        -Wl,-Bdynamic) ;;
        -lgcc_s) args+=(-lgcc_eh -lgcc) ;;
        -pie) args+=(-static) ;;
        *) args+=("$arg") ;;
    esac
done
exec cc "${args[@]}"
