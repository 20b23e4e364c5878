//! Ctrl-C and termination requests: the first SIGINT or SIGTERM sets the
//! libraries' [`Cancel`] flag (with the signal number as its reason), so the running
//! command stops at its next step and reports; a second one ends the process at once
//! with the conventional status (130 for SIGINT, 143 for SIGTERM).

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use emslam_core::cancel::{Cancel, Cancelled};
use signal_hook::consts::{SIGINT, SIGTERM};

/// Installs the handlers and returns the flag they set.
pub fn install() -> anyhow::Result<Cancel> {
    let cancel = Cancel::new();
    let armed = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        // The shutdown is registered first, so it only fires once the first signal
        // has armed it (signal_hook::flag's documented double Ctrl-C pattern).
        signal_hook::flag::register_conditional_shutdown(signal, 128 + signal, armed.clone())?;
        signal_hook::flag::register(signal, armed.clone())?;
        signal_hook::flag::register_usize(signal, cancel.word(), signal as usize)?;
    }
    Ok(cancel)
}

/// The exit status of a command stopped by `c`: 128 + the signal number.
pub fn exit_code(c: Cancelled) -> ExitCode {
    ExitCode::from(u8::try_from(128 + c.reason).unwrap_or(130))
}

/// The signal's name, for messages.
pub fn signal_name(c: Cancelled) -> &'static str {
    match c.reason as i32 {
        SIGTERM => "SIGTERM",
        _ => "Ctrl-C (SIGINT)",
    }
}
