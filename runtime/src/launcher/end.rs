//! How an agent's process ended: what the world decides on (a refusal of the run, a clean
//! exit) is read from the status itself, never from the words it is said in.

use std::fmt;
use std::process::ExitStatus;

/// How a process ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum How {
    /// `exit C`.
    Exit(i32),
    /// `signal S`.
    Signal(i32),
    /// It never ran, or ended with something else that ended (`not started (…)`, `not forked
    /// (…)`, `its fork server ended (…)`): said as it is.
    Other(String),
}

impl How {
    /// The status `waitpid` gave.
    pub fn of(status: ExitStatus) -> Self {
        use std::os::unix::process::ExitStatusExt;
        match (status.code(), status.signal()) {
            (Some(c), _) => How::Exit(c),
            (None, Some(s)) => How::Signal(s),
            _ => How::Other("ended".into()),
        }
    }

    /// What a fork server reported (`exit 0`, `signal 9`, or any other text of its own).
    pub fn reported(text: &str) -> Self {
        let number = |rest: &str| rest.trim().parse::<i32>().ok();
        if let Some(c) = text.strip_prefix("exit ").and_then(number) {
            How::Exit(c)
        } else if let Some(s) = text.strip_prefix("signal ").and_then(number) {
            How::Signal(s)
        } else {
            How::Other(text.to_string())
        }
    }
}

impl fmt::Display for How {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            How::Exit(c) => write!(f, "exit {c}"),
            How::Signal(s) => write!(f, "signal {s}"),
            How::Other(s) => f.write_str(s),
        }
    }
}

/// How an agent's process ended, and what its process group left behind (killed by the world).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct End {
    pub how: How,
    /// `1 process`, `3 processes`: what was still running in its group when it ended.
    pub left_behind: Option<String>,
}

impl End {
    pub fn new(how: How) -> Self {
        Self { how, left_behind: None }
    }

    /// Said as it is (it never ran, or its server ended).
    pub fn said(text: impl Into<String>) -> Self {
        Self::new(How::Other(text.into()))
    }

    /// It refused the run before joining: the agents' bad-input status
    /// ([`ipc::Exit::BadInput`]: a bad scenario, a controller's `mrv_controller_new` saying no).
    pub fn refused_the_run(&self) -> bool {
        self.how == How::Exit(ipc::Exit::BadInput as i32)
    }

    /// It exited with status 0 and left nothing behind.
    pub fn is_clean(&self) -> bool {
        self.how == How::Exit(0) && self.left_behind.is_none()
    }
}

impl fmt::Display for End {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.how)?;
        if let Some(left) = &self.left_behind {
            write!(f, "; left {left} behind (killed)")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_is_read_as_the_status_it_names_and_said_as_it_was() {
        for (text, how) in [
            ("exit 0", How::Exit(0)),
            ("exit 2", How::Exit(2)),
            ("signal 9", How::Signal(9)),
            ("exit two", How::Other("exit two".into())),
            ("killed by a cosmic ray", How::Other("killed by a cosmic ray".into())),
        ] {
            assert_eq!(How::reported(text), how, "{text}");
            assert_eq!(How::reported(text).to_string(), text);
        }
    }

    #[test]
    fn a_refusal_is_the_bad_input_status_whatever_was_left_behind() {
        let mut end = End::new(How::Exit(ipc::Exit::BadInput as i32));
        assert!(end.refused_the_run() && !end.is_clean());
        end.left_behind = Some("1 process".into());
        assert!(end.refused_the_run());
        assert_eq!(end.to_string(), format!("exit {}; left 1 process behind (killed)", ipc::Exit::BadInput as u8));
        assert!(!End::said(format!("exit {}", ipc::Exit::BadInput as u8)).refused_the_run(), "words are not a status");
        assert!(End::new(How::Exit(0)).is_clean());
        let left = End { how: How::Exit(0), left_behind: Some("1 process".into()) };
        assert!(!left.is_clean(), "a process left behind is no clean end");
        assert!(!End::new(How::Signal(9)).refused_the_run());
    }
}
