//! An MRV's own shared-memory files, found by name.
//!
//! iceoryx2 0.10 keeps each publisher's samples in a data segment `/dev/shm/<prefix><hash>_<P>.data`
//! and each publisher → subscriber queue in `/dev/shm/<prefix><hash>_<P>_<S>.connection`, where
//! `P` and `S` are the ports' ids as decimal numbers (`naming_scheme.rs` of iceoryx2). A process
//! that maps one of them reads or writes that service's samples without opening a port, so the
//! world guards them by these names (`runtime::shm_guard`): the files of MRV `I` are those of the
//! publishers on its sensors, command and inbox services, which the world lists with
//! [`crate::WorldPorts::publisher_ids`].

/// An agent's ports, as an intrusion names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Port {
    /// Its sensor samples (a second subscriber reads them).
    Sensors,
    /// Its command service (its one publisher is somebody else's).
    Commands,
    /// Its inbox of neighbour messages (`comms`; a second subscriber reads them).
    Inbox,
}

impl Port {
    pub fn name(self) -> &'static str {
        match self {
            Port::Sensors => "sensors",
            Port::Commands => "commands",
            Port::Inbox => "inbox",
        }
    }
}

/// What a shared-memory file of the run holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// A publisher's samples.
    Data,
    /// One publisher → subscriber queue.
    Connection,
}

/// The publisher whose file `name` (a file name in `/dev/shm`, no folder) is, and what the file
/// holds: `None` for a file that is not a data segment or connection of run `prefix`.
pub fn publisher_of_file(name: &str, prefix: &str) -> Option<(u128, FileKind)> {
    let rest = name.strip_prefix(prefix)?;
    let (stem, kind) = if let Some(s) = rest.strip_suffix(".data") {
        (s, FileKind::Data)
    } else if let Some(s) = rest.strip_suffix(".connection") {
        (s, FileKind::Connection)
    } else {
        return None;
    };
    // `<hash>_<P>` or `<hash>_<P>_<S>`: the publisher is the field after the hash.
    let mut fields = stem.split('_');
    let hash = fields.next()?;
    if hash.is_empty() || !hash.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    let publisher = fields.next()?.parse::<u128>().ok()?;
    let receivers = fields.count();
    match (kind, receivers) {
        (FileKind::Data, 0) | (FileKind::Connection, 1) => Some((publisher, kind)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_files_publisher_is_read_from_its_name() {
        let p = "mrv_peek1_";
        // Names as iceoryx2 0.10 wrote them during a run of 3 MRVs.
        let data = "mrv_peek1_0354a209029e7d094a819e2d4030ea331e6caaf0_1109194485660660252861154766363.data";
        assert_eq!(publisher_of_file(data, p), Some((1109194485660660252861154766363, FileKind::Data)));
        let conn = "mrv_peek1_b9fc73e5c1f646968758453273c6c65cb372831b_158456535489401891282732756507_79228373030590988904504012315.connection";
        assert_eq!(publisher_of_file(conn, p), Some((158456535489401891282732756507, FileKind::Connection)));
        // Another run's, a dynamic config, our own lock and a malformed name are none.
        assert_eq!(publisher_of_file(data, "mrv_peek2_"), None);
        assert_eq!(publisher_of_file("mrv_peek1_112437a1_1029966323146395098300406607387.dynamic", p), None);
        assert_eq!(publisher_of_file("mrv_peek1_lock", p), None);
        assert_eq!(publisher_of_file("mrv_peek1_0354_12_34.data", p), None, "a data segment has one port id");
        assert_eq!(publisher_of_file("mrv_peek1_0354_12.connection", p), None, "a connection has two");
        assert_eq!(publisher_of_file("mrv_peek1_zz_12.data", p), None, "the hash is hex");
        assert_eq!(publisher_of_file("mrv_peek1_ab_-1.data", p), None);
    }
}
