//! One writer of markdown tables: `swarm bench`'s page, the study's (docs/study.md), `swarm
//! mc`'s summary and the latency table. Every row has its header's columns: a row of another
//! width is a bug of its caller, padded or cut to the header and said on stderr, so the table
//! stays a table (docs/performance.md's test checks the bench's rows).

use std::fmt::Write as _;

/// How a column's cells sit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    Left,
    Right,
}

/// A markdown table being filled.
#[derive(Debug, Clone)]
pub struct Table {
    columns: Vec<(String, Align)>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table whose first column, `first`, is left-aligned (what the rows are).
    pub fn new(first: impl Into<String>) -> Self {
        Self { columns: vec![(first.into(), Align::Left)], rows: Vec::new() }
    }

    /// A table whose first column is right-aligned (a number: N, a speed-up).
    pub fn numbered(first: impl Into<String>) -> Self {
        Self { columns: vec![(first.into(), Align::Right)], rows: Vec::new() }
    }

    /// One more column of numbers.
    pub fn right(mut self, header: impl Into<String>) -> Self {
        self.columns.push((header.into(), Align::Right));
        self
    }

    /// One more column of words.
    pub fn left(mut self, header: impl Into<String>) -> Self {
        self.columns.push((header.into(), Align::Left));
        self
    }

    /// Columns of numbers, one per header.
    pub fn rights<S: Into<String>>(mut self, headers: impl IntoIterator<Item = S>) -> Self {
        for h in headers {
            self = self.right(h);
        }
        self
    }

    /// Appends a row: one cell per column.
    pub fn row<S: ToString>(&mut self, cells: impl IntoIterator<Item = S>) -> &mut Self {
        let mut cells: Vec<String> = cells.into_iter().map(|c| c.to_string()).collect();
        let want = self.columns.len();
        if cells.len() != want {
            tracing::warn!("table `{}`: a row of {} cells for {want} columns", self.columns[0].0, cells.len());
            cells.resize(want, String::new());
        }
        self.rows.push(cells);
        self
    }

    /// How many rows it has.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether it has no row.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The table as markdown: the header, the rule with each column's alignment, the rows; a
    /// newline after each line.
    pub fn render(&self) -> String {
        let mut out = String::new();
        let line = |out: &mut String, cells: &mut dyn Iterator<Item = &str>| {
            out.push('|');
            for c in cells {
                let _ = write!(out, " {} |", c.trim());
            }
            out.push('\n');
        };
        line(&mut out, &mut self.columns.iter().map(|(h, _)| h.as_str()));
        out.push('|');
        for (_, a) in &self.columns {
            out.push_str(if *a == Align::Right { "---:|" } else { "---|" });
        }
        out.push('\n');
        for r in &self.rows {
            line(&mut out, &mut r.iter().map(String::as_str));
        }
        out
    }
}

impl Table {
    /// The table as a LaTeX `tabular` with `booktabs` rules (`\\usepackage{booktabs}`), every
    /// cell escaped: what a paper includes with `\\input`.
    pub fn render_latex(&self) -> String {
        let mut out = String::from("\\begin{tabular}{");
        for (_, a) in &self.columns {
            out.push(if *a == Align::Right { 'r' } else { 'l' });
        }
        out.push_str("}\n\\toprule\n");
        let line = |out: &mut String, cells: &mut dyn Iterator<Item = &str>| {
            let cells: Vec<String> = cells.map(|c| latex_escape(c.trim())).collect();
            let _ = writeln!(out, "{} \\\\", cells.join(" & "));
        };
        line(&mut out, &mut self.columns.iter().map(|(h, _)| h.as_str()));
        out.push_str("\\midrule\n");
        for r in &self.rows {
            line(&mut out, &mut r.iter().map(String::as_str));
        }
        out.push_str("\\bottomrule\n\\end{tabular}\n");
        out
    }
}

/// `text` safe in LaTeX's text mode: its special characters escaped, and the few non-ASCII
/// signs the tables use (`−`, `×`, `≤`, `≥`, `–`) as LaTeX.
pub fn latex_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '\\' => out.push_str("\\textbackslash{}"),
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                out.push('\\');
                out.push(c);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            '−' => out.push_str("$-$"),
            '×' => out.push_str("$\\times$"),
            '≤' => out.push_str("$\\le$"),
            '≥' => out.push_str("$\\ge$"),
            '–' => out.push_str("--"),
            _ => out.push(c),
        }
    }
    out
}

impl std::fmt::Display for Table {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.render())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_renders_its_header_rule_and_rows() {
        let mut t = Table::new("case").right("ticks/s").left("note");
        t.row(["a", "12", "fine"]).row(["b", "3", ""]);
        assert_eq!(t.render(), "| case | ticks/s | note |\n|---|---:|---|\n| a | 12 | fine |\n| b | 3 |  |\n");
        let mut n = Table::numbered("N").rights(["x", "y"]);
        n.row([1, 2, 3]);
        assert_eq!(n.to_string(), "| N | x | y |\n|---:|---:|---:|\n| 1 | 2 | 3 |\n");
        assert_eq!((n.len(), n.is_empty()), (1, false));
    }

    #[test]
    fn a_table_renders_as_latex_with_every_special_character_escaped() {
        let mut t = Table::new("metric").right("b − a");
        t.row(["min_separation", "+0.50 [−0.1, 1.2]"]).row(["50 % & more", "≤ 3"]);
        assert_eq!(
            t.render_latex(),
            "\\begin{tabular}{lr}\n\\toprule\nmetric & b $-$ a \\\\\n\\midrule\nmin\\_separation & +0.50 [$-$0.1, 1.2] \\\\\n50 \\% \\& more & $\\le$ 3 \\\\\n\\bottomrule\n\\end{tabular}\n"
        );
    }

    #[test]
    fn a_row_of_another_width_is_padded_or_cut_to_the_header() {
        let mut t = Table::new("a").right("b").right("c");
        t.row(["1", "2"]).row(["1", "2", "3", "4"]);
        assert_eq!(t.render(), "| a | b | c |\n|---|---:|---:|\n| 1 | 2 |  |\n| 1 | 2 | 3 |\n");
    }
}
