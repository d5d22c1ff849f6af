//! The `navsynth` binary; see the library crate for the commands.

use std::io::IsTerminal;
use std::process::ExitCode;

fn main() -> ExitCode {
    let (mut out, mut err) = (std::io::stdout(), std::io::stderr());
    let color = err.is_terminal();
    let code = navsynth::run(
        std::env::args_os(),
        &mut navsynth::Io {
            out: &mut out,
            err: &mut err,
            color,
        },
    );
    ExitCode::from(code.clamp(0, 255) as u8)
}
