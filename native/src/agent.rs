//! One MRV's controller from a library, called once per tick: the sample and inbox passed in
//! place, the reply checked as the world checks it, and a failed step or a reply the world
//! would drop held (the last valid reply sent again, `Command::held` saying why), as the Python
//! kit holds them: the hold is in the run's results, and the failure said on stderr with the
//! MRV and the tick.

use std::ffi::c_void;
use std::sync::Arc;

use ipc::controller::{REFUSAL_BYTES, Reply};
use ipc::{Command, Declaration, Declared, Held, Inbox, Mode, ReplyLimits, SensorSample};

use crate::library::{Library, LoadError};
use crate::spec::{OwnedSpec, SpecInput};

/// Failures of one kind said in full before the rest are only counted.
const SAID_PER_KIND: u32 = 10;

/// A controller made by a library for one MRV.
pub struct NativeAgent {
    id: u32,
    handle: *mut c_void,
    limits: ReplyLimits,
    /// The tick's reply, filled by the library.
    reply: Reply,
    /// The last valid reply (before the first: stand still, as the kit does).
    held: Reply,
    errors: u64,
    /// What `mrv_controller_declare` declared (nothing without it).
    declared: Option<Declared>,
    /// Failed ticks by `Held` reason (its value as the index).
    said: [u32; 8],
    // The spec outlives the controller, which may keep its pointers; the library outlives both.
    _spec: OwnedSpec,
    lib: Arc<Library>,
}

impl NativeAgent {
    /// Calls the library's `mrv_controller_new`; its refusal (NULL) is an error with its reason.
    pub fn new(lib: Arc<Library>, input: &SpecInput<'_>) -> Result<Self, LoadError> {
        let spec = OwnedSpec::new(input);
        let mut why = vec![0u8; REFUSAL_BYTES];
        // SAFETY: the spec and its strings live as long as the controller; `why` holds
        // `REFUSAL_BYTES`, which the ABI tells the library.
        let handle = unsafe { (lib.new)(spec.spec(), why.as_mut_ptr().cast(), why.len()) };
        if handle.is_null() {
            // A library that wrote no NUL still gets its text read no further than the buffer.
            let end = why.iter().position(|&b| b == 0).unwrap_or(why.len());
            let text = String::from_utf8_lossy(&why[..end]).trim().to_string();
            let why = if text.is_empty() { "mrv_controller_new returned NULL and said no reason".into() } else { text };
            return Err(LoadError::Refused { path: lib.path().display().to_string(), id: input.id, why });
        }
        let mut agent = Self {
            id: input.id,
            handle,
            limits: input.constants.limits,
            reply: Reply::default(),
            held: Reply { mode: Mode::Stopped as u8, ..Reply::default() },
            errors: 0,
            declared: None,
            said: [0; 8],
            _spec: spec,
            lib,
        };
        if let Some(declare) = agent.lib.declare {
            let mut wire = Declaration::default();
            // SAFETY: the handle is the library's own; the declaration is valid for the call.
            let status = unsafe { declare(agent.handle, &mut wire) };
            let failed = |why: String| LoadError::Declaration {
                path: agent.lib.path().display().to_string(),
                id: input.id,
                why,
            };
            if status != 0 {
                return Err(failed(format!("returned {status} (0: declared)")));
            }
            let declared = Declared::from_wire(&wire).map_err(|e| failed(e.to_string()))?;
            agent.limits = agent.limits.with_declared_modes(declared.modes.len());
            agent.held = Reply { mode: Mode::Stopped as u8, ..Reply::cleared(declared.values.len()) };
            agent.declared = Some(declared).filter(|d| !d.is_empty());
        }
        Ok(agent)
    }

    /// What the library declared of its own (`mrv_controller_declare`), if anything.
    pub fn declared(&self) -> Option<&Declared> {
        self.declared.as_ref()
    }

    pub fn id(&self) -> u32 {
        self.id
    }

    /// Ticks whose reply was held after a failed step or a reply the world would drop.
    pub fn errors(&self) -> u64 {
        self.errors
    }

    /// One tick: the library's step on this sample and inbox, its reply as the tick's command.
    pub fn tick_with(&mut self, s: &SensorSample, inbox: Option<&Inbox>) -> Command {
        let tick = s.header.tick;
        self.reply = Reply::cleared(self.declared.as_ref().map_or(0, |d| d.values.len()));
        let inbox = inbox.map_or(std::ptr::null(), |i| i as *const Inbox);
        // SAFETY: the handle is the library's own; the sample, inbox and reply are valid for
        // the call, which is all the ABI lets the library keep them.
        let status = unsafe { (self.lib.step)(self.handle, s, inbox, &mut self.reply) };
        if status != 0 {
            return self.hold(tick, Held::StepError, &format!("mrv_controller_step returned {status}"));
        }
        let cmd = self.reply.to_command(self.id, tick);
        match check(&cmd, &self.limits) {
            None => {
                self.held = self.reply;
                cmd
            }
            Some((why, detail)) => self.hold(tick, why, &format!("reply.{detail}")),
        }
    }

    /// The last valid reply as the command of `tick`, held for `why`, and the failure said.
    fn hold(&mut self, tick: u64, why: Held, detail: &str) -> Command {
        self.errors += 1;
        let n = &mut self.said[why as usize];
        *n += 1;
        if *n <= SAID_PER_KIND {
            let more = if *n == SAID_PER_KIND { " (further failures of this kind are only counted)" } else { "" };
            let (id, kind) = (self.id, why.name());
            eprintln!("mrv-agent: MRV {id}, tick {tick}: {detail}: {kind}; holding the last valid reply{more}");
        }
        let mut cmd = self.held.to_command(self.id, tick);
        cmd.held = why as u8;
        cmd
    }

    /// The line said at the end of a run with failed steps.
    pub fn summary(&self) -> Option<String> {
        (self.errors > 0).then(|| {
            let kinds: Vec<String> = (0..self.said.len() as u8)
                .filter_map(|v| Held::from_u8(v).filter(|_| self.said[v as usize] > 0))
                .map(|h| format!("{} {}", self.said[h as usize], h.name()))
                .collect();
            format!(
                "MRV {}: {} tick{} held the last valid reply ({})",
                self.id,
                self.errors,
                if self.errors == 1 { "" } else { "s" },
                kinds.join(", ")
            )
        })
    }
}

impl Drop for NativeAgent {
    fn drop(&mut self) {
        // SAFETY: made by this library's `new`, freed once.
        unsafe { (self.lib.free)(self.handle) }
    }
}

/// The world's check of a reply (`ipc::drop_detail`), as the hold it becomes here, plus the
/// kit's own check of `update_dim`.
fn check(c: &Command, limits: &ReplyLimits) -> Option<(Held, String)> {
    if c.update_dim > 3 {
        return Some((Held::WrongType, format!("update_dim = {} (0-3)", c.update_dim)));
    }
    let (reason, detail) = ipc::drop_detail(c, limits)?;
    Some((reason.as_held().unwrap_or(Held::WrongType), detail))
}
