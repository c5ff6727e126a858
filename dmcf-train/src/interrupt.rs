//! Ctrl-C (SIGINT, and SIGTERM from a scheduler) as a request to stop cleanly: long commands
//! (`train`, `rollout`) check [`requested`] between steps and save what they have (a
//! checkpoint, the frames done) before exiting non-zero. A second signal exits at once.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Installs the handler (once per process; later calls do nothing). Only commands that check
/// [`requested`] install it: for any other, Ctrl-C ends the process at once as usual.
pub fn install() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = ctrlc::set_handler(|| {
            if REQUESTED.swap(true, Ordering::SeqCst) {
                eprintln!("interrupted again: exiting without saving");
                std::process::exit(130);
            }
            eprintln!("interrupt: stopping after the current step (again to exit at once)");
        });
    });
}

/// Whether a stop was requested.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}
