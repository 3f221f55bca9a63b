//! The `ember` binary: everything happens in the `ember-cli` library.
#![deny(unsafe_code)]

fn main() -> std::process::ExitCode {
    ember_cli::main()
}
