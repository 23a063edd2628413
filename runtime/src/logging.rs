//! What `swarm` says on stderr, through `tracing`: progress at `info` as plain lines,
//! `warning: …` and `error: …` for the rest, and iceoryx2's own log routed into the same
//! filter. `RUST_LOG` chooses (`RUST_LOG=warn` keeps only warnings; `RUST_LOG=debug` adds the
//! phases of start-up with their times; `RUST_LOG=iceoryx2_bb_loggers=debug` iceoryx2's
//! internals).

use std::fmt;
use std::sync::RwLock;

use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::{LevelFilter, Targets};
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::{FmtContext, FormatEvent, FormatFields};
use tracing_subscriber::registry::LookupSpan;

/// The filter when `RUST_LOG` is not set: our progress and warnings, iceoryx2's and Zenoh's
/// errors only (both are chatty at `info` about things a user cannot act on).
pub const DEFAULT_FILTER: &str = "info,iceoryx2_bb_loggers=error,zenoh=error,zenoh_transport=error,\
                                  zenoh_link_tcp=error,zenoh_link_tls=error,foxglove=warn,\
                                  foxglove::log_sink_set=off";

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

/// Where warnings and errors go besides stderr (the Foxglove stream's `/log`), with their text.
pub type Tap = Box<dyn Fn(Level, &str) + Send + Sync>;

static TAP: RwLock<Option<Tap>> = RwLock::new(None);

/// Sends every warning and error from now on to `tap` too (`None`: stop).
pub fn set_tap(tap: Option<Tap>) {
    *TAP.write().unwrap_or_else(|e| e.into_inner()) = tap;
}

/// Forwards the warnings and errors that pass the filter to the [`TAP`], if one is set.
struct TapLayer;

impl<S: Subscriber> tracing_subscriber::Layer<S> for TapLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: tracing_subscriber::layer::Context<'_, S>) {
        // The SDK's own warnings stay on stderr: sending them would log from inside its logging.
        if *event.metadata().level() > Level::WARN || event.metadata().target().starts_with("foxglove") {
            return;
        }
        let guard = TAP.read().unwrap_or_else(|e| e.into_inner());
        let Some(tap) = guard.as_ref() else { return };
        let mut text = MessageText(String::new());
        event.record(&mut text);
        tap(*event.metadata().level(), &text.0);
    }
}

/// The fields of an event as the plain format prints them (`message` bare, others `k=v`).
struct MessageText(String);

impl tracing::field::Visit for MessageText {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn fmt::Debug) {
        use std::fmt::Write as _;
        if !self.0.is_empty() {
            self.0.push(' ');
        }
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        } else {
            let _ = write!(self.0, "{}={value:?}", field.name());
        }
    }
}

/// iceoryx2's level for a filter whose finest level is `finest` (`None`: it lets nothing
/// through). iceoryx2 decides before it formats, so it must let through all the filter may want.
fn iceoryx_level(finest: Option<LevelFilter>) -> iceoryx2::prelude::LogLevel {
    use iceoryx2::prelude::LogLevel;
    match finest {
        Some(LevelFilter::OFF) | None => LogLevel::Fatal,
        Some(LevelFilter::ERROR) => LogLevel::Error,
        Some(LevelFilter::WARN) => LogLevel::Warn,
        Some(LevelFilter::INFO) => LogLevel::Info,
        Some(LevelFilter::DEBUG) => LogLevel::Debug,
        _ => LogLevel::Trace,
    }
}

/// The filter `RUST_LOG` asks for (`target=level,…`, as `tracing`'s `Targets` parses it), or
/// [`DEFAULT_FILTER`] when it is unset; a value that does not parse is the default too, and
/// the error says why (printed once the subscriber is up, so that it is not lost).
fn filter_from_env() -> (Targets, Option<String>) {
    filter_of(std::env::var("RUST_LOG"))
}

/// [`filter_from_env`] of the variable's value as `std::env::var` gives it.
fn filter_of(value: Result<String, std::env::VarError>) -> (Targets, Option<String>) {
    let default = || DEFAULT_FILTER.parse::<Targets>().unwrap_or_default();
    match value {
        Err(std::env::VarError::NotPresent) => (default(), None),
        Err(e) => (default(), Some(format!("RUST_LOG: {e}; using the default filter"))),
        Ok(v) => match v.parse::<Targets>() {
            Ok(f) => (f, None),
            Err(e) => (
                default(),
                Some(format!(
                    "RUST_LOG={v:?}: {e} (expected `level` or `target=level,…`, e.g. `warn` or \
                     `info,runner=debug`); using the default filter"
                )),
            ),
        },
    }
}

/// Installs the subscriber on stderr (with the [`TAP`] layer) and sets iceoryx2's level to the
/// filter's finest. Both executables filter by target and level only (no `EnvFilter`: its
/// span-field and regular-expression directives were never used, and its regex engine was
/// 21 s of a cold release build's 499 s of compiler time, docs/development.md).
pub fn init() {
    use tracing_subscriber::layer::SubscriberExt as _;
    use tracing_subscriber::util::SubscriberInitExt as _;
    let (filter, bad) = filter_from_env();
    // iceoryx2 decides before it formats: let through what the filter might want at all.
    let finest = filter.iter().map(|(_, l)| l).chain(filter.default_level()).max();
    iceoryx2::prelude::set_log_level(iceoryx_level(finest));
    let stderr = tracing_subscriber::fmt::layer().with_writer(std::io::stderr).event_format(Plain);
    tracing_subscriber::registry().with(filter).with(stderr).with(TapLayer).init();
    if let Some(bad) = bad {
        tracing::warn!("{bad}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rust_log_is_read_by_target_and_level_and_a_bad_value_is_said() {
        let (f, bad) = filter_of(Ok("warn,runner=debug".into()));
        assert!(bad.is_none());
        assert_eq!(f.default_level(), Some(LevelFilter::WARN));
        assert!(f.would_enable("runner::world_process", &Level::DEBUG));
        assert!(!f.would_enable("runtime", &Level::INFO));
        let (f, bad) = filter_of(Ok("runner=loud".into()));
        let said = bad.expect("a bad value is said");
        assert!(said.contains("RUST_LOG=\"runner=loud\"") && said.contains("using the default filter"), "{said}");
        assert_eq!(f.default_level(), Some(LevelFilter::INFO), "the default filter instead");
        let (f, bad) = filter_of(Err(std::env::VarError::NotPresent));
        assert!(bad.is_none());
        assert!(!f.would_enable("iceoryx2_bb_loggers", &Level::WARN), "iceoryx2 kept to its errors");
    }
}
