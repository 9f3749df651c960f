//! What the planner's examples share.

/// The planner's `tracing` events on stderr, filtered by `ASCENT_LOG` (e.g.
/// `ASCENT_LOG=ascent_planner::sqp=trace`).
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_env("ASCENT_LOG"))
        .with_ansi(false)
        .with_writer(std::io::stderr)
        .init();
}
