//! Whose process holds a port: the pid in an iceoryx2 node id, traced up the process tree to
//! the agent process the world started.
//!
//! An agent program may run its controller in a child (`sh -c …`, a Python launcher), so a
//! port of MRV `I` is its own when the pid that opened it is the process the world started
//! for `I` or a descendant of it.

/// How far up the process tree a port's pid is traced (a wrapper or two, never a long chain).
const MAX_DEPTH: usize = 16;

/// The parent of `pid`, from `/proc/<pid>/stat` (`None` once it is gone).
pub fn parent_of(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // `pid (comm) state ppid …`: comm may hold spaces and parentheses, so read after the last `)`.
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(1)?.parse().ok()
}

/// Whether process `pid` has ended (gone from `/proc`, or a zombie not reaped yet).
pub fn is_gone(pid: u32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return true };
    // `pid (comm) state …`: the state follows the last `)`.
    let state = stat.rfind(')').and_then(|i| stat[i + 1..].split_whitespace().next());
    matches!(state, Some("Z" | "X") | None)
}

/// `pid`, then its parent, grandparent, … (at most [`MAX_DEPTH`], stopping at init). Lazy: a
/// parent is read from `/proc` only when it is asked for (`std::iter::successors` reads one
/// ahead, which cost a read for every port of every agent that was its own).
pub fn lineage(pid: u32) -> Lineage {
    Lineage { last: pid, yielded: 0 }
}

/// See [`lineage`].
pub struct Lineage {
    last: u32,
    yielded: usize,
}

impl Iterator for Lineage {
    type Item = u32;
    fn next(&mut self) -> Option<u32> {
        if self.yielded >= MAX_DEPTH || self.last == 0 {
            return None;
        }
        if self.yielded > 0 {
            self.last = parent_of(self.last).filter(|&q| q > 1).unwrap_or(0);
            if self.last == 0 {
                return None;
            }
        }
        self.yielded += 1;
        Some(self.last)
    }
}

/// Whether `pid` is `ancestor` or one of its descendants.
pub fn descends_from(pid: u32, ancestor: u32) -> bool {
    pid != 0 && lineage(pid).any(|p| p == ancestor)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_descends_from_its_parent_and_not_the_other_way() {
        let me = std::process::id();
        let mut child = std::process::Command::new("sleep").arg("5").spawn().expect("sleep");
        let pid = child.id();
        assert_eq!(parent_of(pid), Some(me));
        assert!(descends_from(pid, me));
        assert!(descends_from(me, me));
        assert!(!descends_from(me, pid));
        assert!(!descends_from(0, me), "an unreadable pid is nobody's");
        assert!(!is_gone(pid) && !is_gone(me));
        child.kill().unwrap();
        // Killed, not reaped yet: a zombie has ended.
        for _ in 0..200 {
            if is_gone(pid) {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(is_gone(pid), "a killed child is gone before it is reaped");
        child.wait().unwrap();
        assert!(is_gone(pid));
        assert_eq!(parent_of(pid), None, "a reaped process has no parent");
        assert_eq!(lineage(me).next(), Some(me));
        assert!(lineage(me).count() >= 2, "this test has a parent");
    }
}
