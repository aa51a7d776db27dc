//! SIGTERM and SIGINT for `springride run`, from the process's first instant: a stop signal at
//! any moment — during start-up too — ends in a clean stop (the recording finalised, the
//! summary written, exit 0), never in the default action (killed with the files unfinalised).
//!
//! [`hold`] blocks both signals (`pthread_sigmask`) before anything else runs (the binary's
//! `main`, before the command line is parsed); a signal that arrives while they are blocked
//! stays pending. [`stop_on_signal`], called first inside the daemon's runtime, installs the
//! handlers (tokio's), then unblocks: a pending signal is delivered to them at once. Each asks
//! the daemon's [`Shutdown`] to stop; [`super::Running::run`] ends at that request, whenever it
//! was made. A signal after the first is caught and ignored (the stop is already under way).
//! The one window left is between `exec` and `main`'s first line (the static binary's start:
//! microseconds), where the kernel's default action applies to any process.

use anyhow::Context;
use tokio::signal::unix::{signal, SignalKind};

use crate::sources::Shutdown;

/// SIGTERM and SIGINT as a signal set.
fn stop_signals() -> libc::sigset_t {
    // SAFETY: sigemptyset initialises the set; sigaddset with valid signal numbers.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::sigaddset(&mut set, libc::SIGINT);
        set
    }
}

/// Block (`how` = `SIG_BLOCK`) or unblock (`SIG_UNBLOCK`) SIGTERM and SIGINT on this thread.
fn mask(how: libc::c_int) {
    let set = stop_signals();
    // SAFETY: a valid set, no old mask asked for.
    unsafe {
        libc::pthread_sigmask(how, &set, std::ptr::null_mut());
    }
}

/// Hold SIGTERM and SIGINT (pending until [`stop_on_signal`] or [`release`]): the first line
/// of the binary's `main`, before any thread is started (threads inherit the mask).
pub fn hold() {
    mask(libc::SIG_BLOCK);
}

/// Undo [`hold`] (a command other than `run`: the signals' default action again, a pending
/// one delivered now).
pub fn release() {
    mask(libc::SIG_UNBLOCK);
}

/// Install the SIGTERM and SIGINT handlers, each requesting `shutdown` (logged as `SIGTERM:
/// finishing` / `SIGINT: finishing`), then [`release`] the held signals: one that arrived
/// since [`hold`] is handled now. Inside a tokio runtime (the listener is a task on it).
pub fn stop_on_signal(shutdown: &Shutdown) -> anyhow::Result<()> {
    let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    let mut int = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    let shutdown = shutdown.clone();
    tokio::spawn(async move {
        tokio::select! {
            _ = term.recv() => tracing::info!("SIGTERM: finishing"),
            _ = int.recv() => tracing::info!("SIGINT: finishing"),
        }
        shutdown.request();
    });
    release();
    Ok(())
}
