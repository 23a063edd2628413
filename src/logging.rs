//! What `swarm` says on stderr, through `tracing`: progress at `info` as plain lines,
//! `warning: …` and `error: …` for the rest, and iceoryx2's own log routed into the same
//! filter. `RUST_LOG` chooses (`RUST_LOG=warn` keeps only warnings; `RUST_LOG=debug` adds the
//! phases of start-up with their times; `RUST_LOG=iceoryx2_bb_loggers=debug` iceoryx2's
//! internals).

use std::fmt;

use tracing::{Event, Level, Subscriber};
use tracing_subscriber::EnvFilter;
use tracing_subscriber::filter::LevelFilter;
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::{FmtContext, FormatEvent, FormatFields};
use tracing_subscriber::registry::LookupSpan;

/// The filter when `RUST_LOG` is not set: our progress and warnings, iceoryx2's and Zenoh's
/// errors only (both are chatty at `info` about things a user cannot act on).
pub const DEFAULT_FILTER: &str = "info,iceoryx2_bb_loggers=error,zenoh=error,zenoh_transport=error,\
                                  zenoh_link_tcp=error,zenoh_link_tls=error";

/// Lines as a person reads them: no timestamps, no module paths except at debug and trace.
struct Plain;

impl<S, N> FormatEvent<S, N> for Plain
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(&self, ctx: &FmtContext<'_, S, N>, mut w: Writer<'_>, event: &Event<'_>) -> fmt::Result {
        let m = event.metadata();
        match *m.level() {
            Level::ERROR => write!(w, "error: ")?,
            Level::WARN => write!(w, "warning: ")?,
            Level::INFO => {}
            level => write!(w, "{} {}: ", level.as_str().to_ascii_lowercase(), m.target())?,
        }
        ctx.field_format().format_fields(w.by_ref(), event)?;
        writeln!(w)
    }
}

/// Installs the subscriber on stderr and sets iceoryx2's level to the filter's finest.
pub fn init() {
    use iceoryx2::prelude::LogLevel;
    // iceoryx2 decides before it formats: let through what the filter might want at all. The
    // default filter keeps it to errors; a user's filter gets its finest level.
    let (filter, iceoryx) = match EnvFilter::try_from_default_env() {
        Ok(f) => {
            let level = match f.max_level_hint() {
                Some(LevelFilter::OFF) => LogLevel::Fatal,
                Some(LevelFilter::ERROR) => LogLevel::Error,
                Some(LevelFilter::WARN) => LogLevel::Warn,
                Some(LevelFilter::INFO) => LogLevel::Info,
                Some(LevelFilter::DEBUG) => LogLevel::Debug,
                _ => LogLevel::Trace,
            };
            (f, level)
        }
        Err(_) => (EnvFilter::new(DEFAULT_FILTER), LogLevel::Error),
    };
    iceoryx2::prelude::set_log_level(iceoryx);
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).event_format(Plain).init();
}
