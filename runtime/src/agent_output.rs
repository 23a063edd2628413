//! What an agent prints: copied to the world's stderr a line at a time, each line prefixed with
//! the agent (and under Monte Carlo the run's condition and seed), bounded and escaped.

/// What the lines of an agent's output are prefixed with before `agent I`: set by Monte Carlo
/// to the run's condition and seed (`mine seed 4`), and changed between the runs of warm
/// agents, whose processes serve many.
pub type Label = std::sync::Arc<std::sync::RwLock<String>>;

/// The longest line of an agent's output the world prints whole (bytes); the rest of a longer
/// one is cut and counted, so an agent that prints without a newline costs the world at most
/// this much memory.
pub const MAX_LINE: usize = 64 * 1024;

/// Copies what `who` (`agent I`, `agents A..B`) prints to this process's stderr, a line at a
/// time, as `[agent I] …` (`[LABEL, agent I] …` under a [`Label`]), on a small thread of its own, which ends with the
/// agent's output. Each line is written with one call under stderr's lock, so lines of
/// different agents never interleave; control characters are escaped (a program cannot move
/// the terminal's cursor or change its colours through the world), and a line longer than
/// [`MAX_LINE`] is cut there and said so.
pub(crate) fn prefix_lines(who: String, reader: std::io::PipeReader, label: Option<Label>) {
    use std::io::{Read, Write};
    let copy = {
        let who = who.clone();
        move || {
            let mut r = reader;
            let mut lines = Lines::default();
            let mut chunk = vec![0u8; 8192];
            let mut say = |line: &[u8], cut: usize| {
                let raw = String::from_utf8_lossy(line);
                let text = printable(&raw);
                let who = match &label {
                    Some(l) => format!("{}, {who}", l.read().map(|s| s.clone()).unwrap_or_default()),
                    None => who.clone(),
                };
                let tail = if cut > 0 { format!(" … ({cut} more bytes of this line cut)") } else { String::new() };
                let _ = writeln!(std::io::stderr().lock(), "[{who}] {text}{tail}");
            };
            loop {
                match r.read(&mut chunk) {
                    Ok(0) | Err(_) => return lines.finish(&mut say),
                    Ok(n) => lines.push(&chunk[..n], &mut say),
                }
            }
        }
    };
    let name = format!("{}-stderr", who.replace(' ', "-"));
    let thread = std::thread::Builder::new().name(name).stack_size(64 * 1024).spawn(copy);
    if thread.is_err() {
        tracing::warn!("{who}: cannot start the thread that prefixes its output; it is lost");
    }
}

/// An output split into lines of at most [`MAX_LINE`] bytes: what is past it is dropped and
/// counted, so the memory held stays bounded whatever an agent prints.
#[derive(Default)]
struct Lines {
    pending: Vec<u8>,
    /// Bytes of the current line dropped past [`MAX_LINE`].
    cut: usize,
}

impl Lines {
    /// Takes `bytes` and hands each line they complete to `say` (without its `\n` or `\r\n`),
    /// with the bytes cut from it.
    fn push(&mut self, mut bytes: &[u8], say: &mut impl FnMut(&[u8], usize)) {
        while let Some(at) = bytes.iter().position(|&b| b == b'\n') {
            self.take(&bytes[..at]);
            if self.cut == 0 && self.pending.last() == Some(&b'\r') {
                self.pending.pop();
            }
            say(&self.pending, self.cut);
            self.pending.clear();
            self.cut = 0;
            bytes = &bytes[at + 1..];
        }
        self.take(bytes);
    }

    /// The end of the output: a last line without its newline is said too.
    fn finish(&mut self, say: &mut impl FnMut(&[u8], usize)) {
        if !self.pending.is_empty() || self.cut > 0 {
            say(&self.pending, self.cut);
        }
        self.pending.clear();
        self.cut = 0;
    }

    fn take(&mut self, bytes: &[u8]) {
        let room = MAX_LINE.saturating_sub(self.pending.len());
        let kept = bytes.len().min(room);
        self.pending.extend_from_slice(&bytes[..kept]);
        self.cut += bytes.len() - kept;
    }
}

/// `text` with its control characters (but tab) escaped as `\u{1b}`, so a line an agent
/// printed can move no cursor and colour nothing on the world's terminal.
pub fn printable(text: &str) -> std::borrow::Cow<'_, str> {
    if !text.chars().any(|c| c.is_control() && c != '\t') {
        return std::borrow::Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        if c.is_control() && c != '\t' {
            out.extend(c.escape_unicode());
        } else {
            out.push(c);
        }
    }
    std::borrow::Cow::Owned(out)
}

#[cfg(test)]
mod line_tests {
    use super::*;

    fn lines_of(chunks: &[&[u8]]) -> Vec<(String, usize)> {
        let mut out = Vec::new();
        let mut l = Lines::default();
        let mut say = |b: &[u8], cut: usize| out.push((String::from_utf8_lossy(b).into_owned(), cut));
        for c in chunks {
            l.push(c, &mut say);
        }
        l.finish(&mut say);
        out
    }

    #[test]
    fn lines_are_cut_at_the_bound_and_memory_stays_flat() {
        assert_eq!(
            lines_of(&[b"a\nb", b"c\r\n", b"tail"]),
            vec![("a".into(), 0), ("bc".into(), 0), ("tail".into(), 0)]
        );
        let long = vec![b'x'; 3 * MAX_LINE + 5];
        let mut l = Lines::default();
        let mut said = Vec::new();
        for part in long.chunks(8192) {
            l.push(part, &mut |b: &[u8], cut| said.push((b.len(), cut)));
            assert!(l.pending.capacity() <= 2 * MAX_LINE, "the buffer stays bounded");
        }
        l.push(b"\nok\n", &mut |b: &[u8], cut| said.push((b.len(), cut)));
        assert_eq!(said, vec![(MAX_LINE, 2 * MAX_LINE + 5), (2, 0)]);
    }

    #[test]
    fn control_characters_are_escaped_but_tabs_kept() {
        assert_eq!(printable("plain\ttext"), "plain\ttext");
        assert_eq!(printable("\u{1b}[31mred"), "\\u{1b}[31mred");
        assert_eq!(printable("bell\u{7}"), "bell\\u{7}");
    }
}
