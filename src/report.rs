//! Plain-text tables for summaries: frames per room (rows) and per sequence or set (columns), in the
//! layout of the paper's dataset table; and the escaping of text for the HTML reports.

use std::collections::BTreeMap;

/// A table with one row per room and one column per `(name, counts per room)`, plus a total row.
/// Rooms are listed in the order given, then any others found, alphabetically.
pub fn room_table(columns: &[(String, BTreeMap<String, usize>)], rooms: &[&str]) -> String {
    let mut all: Vec<String> = rooms.iter().map(|r| r.to_string()).collect();
    for (_, counts) in columns {
        for room in counts.keys() {
            if !all.contains(room) {
                all.push(room.clone());
            }
        }
    }
    all[rooms.len()..].sort();
    let width = columns
        .iter()
        .map(|(n, _)| n.len())
        .max()
        .unwrap_or(0)
        .max(6);
    let label_width = all.iter().map(String::len).max().unwrap_or(0).max(6);
    let mut out = format!("{:<label_width$}", "room");
    for (name, _) in columns {
        out.push_str(&format!(" {name:>width$}"));
    }
    out.push('\n');
    for room in &all {
        out.push_str(&format!("{room:<label_width$}"));
        for (_, counts) in columns {
            out.push_str(&format!(
                " {:>width$}",
                counts.get(room).copied().unwrap_or(0)
            ));
        }
        out.push('\n');
    }
    out.push_str(&format!("{:<label_width$}", "total"));
    for (_, counts) in columns {
        out.push_str(&format!(" {:>width$}", counts.values().sum::<usize>()));
    }
    out
}

/// Escapes text for HTML.
pub fn escape_html(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_lists_known_rooms_first_then_others_and_totals() {
        let a: BTreeMap<String, usize> = [("CR-A".to_string(), 3), ("ZZ-A".to_string(), 1)].into();
        let b: BTreeMap<String, usize> = [("1PO-A".to_string(), 2)].into();
        let t = room_table(
            &[("seq2_cloudy3".into(), a), ("seq2_night1".into(), b)],
            &["1PO-A", "CR-A"],
        );
        let lines: Vec<&str> = t.lines().collect();
        assert!(
            lines[1].starts_with("1PO-A") && lines[1].ends_with(" 0            2"),
            "{t}"
        );
        assert!(lines[3].starts_with("ZZ-A"));
        assert!(
            lines[4].starts_with("total") && lines[4].ends_with("4            2"),
            "{t}"
        );
    }
}
