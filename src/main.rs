//! The `drivesweep` command: parse the arguments, run, map the result to an
//! exit status. Everything else lives in the library.

use std::process::ExitCode;

fn main() -> ExitCode {
    drivesweep::cli::main()
}
