//! Diagnostics on stderr through `tracing`: by default warnings and gaitlab's own info events
//! (the planner's iteration log, target `gaitlab::sqp`); `-v` adds debug, `-vv` trace, `-q`
//! leaves errors only; a set `RUST_LOG` chooses instead. Results go to stdout, never here.

use tracing_subscriber::EnvFilter;

/// The filter of `-v` (counted) and `-q` when `RUST_LOG` is not set. Directives match target
/// prefixes, so `gaitlab` covers `gaitlab::sqp`, `gaitlab_planner::…` and `gaitlab_sim::…`.
pub fn default_filter(verbose: u8, quiet: bool) -> &'static str {
    match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn,gaitlab=info",
        (false, 1) => "warn,gaitlab=debug",
        (false, _) => "warn,gaitlab=trace",
    }
}

/// The filter in force: `RUST_LOG` when set and valid, else [`default_filter`].
pub fn filter(verbose: u8, quiet: bool) -> EnvFilter {
    EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new(default_filter(verbose, quiet)))
}

/// Installs the stderr subscriber for the process (once, first thing in `main`).
pub fn init(verbose: u8, quiet: bool) {
    tracing_subscriber::fmt()
        .with_env_filter(filter(verbose, quiet))
        .with_writer(std::io::stderr)
        .without_time()
        .with_target(verbose > 0)
        .init();
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing::Level;

    /// Whether an event of `level` at target `gaitlab::sqp` passes the filter of `-v`/`-q`.
    fn shows(verbose: u8, quiet: bool, level: Level) -> bool {
        let subscriber = tracing_subscriber::fmt()
            .with_env_filter(EnvFilter::new(default_filter(verbose, quiet)))
            .with_writer(std::io::sink)
            .finish();
        tracing::subscriber::with_default(subscriber, || match level {
            Level::INFO => tracing::enabled!(target: "gaitlab::sqp", Level::INFO),
            Level::DEBUG => tracing::enabled!(target: "gaitlab::sqp", Level::DEBUG),
            _ => tracing::enabled!(target: "gaitlab::sqp", Level::TRACE),
        })
    }

    #[test]
    fn the_iteration_log_shows_by_default_and_quiet_hides_it() {
        assert!(shows(0, false, Level::INFO));
        assert!(!shows(0, false, Level::DEBUG));
        assert!(shows(1, false, Level::DEBUG));
        assert!(shows(2, false, Level::TRACE));
        assert!(!shows(0, true, Level::INFO));
    }
}
