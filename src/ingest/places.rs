//! `localization/places.lst`: one `<image file name> <room label>` line per frame.

use std::collections::HashMap;

/// A line of places.lst that could not be used, with its 1-based number.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlacesProblem {
    /// 1-based line number.
    pub line: usize,
    /// The image named on the line, where one is.
    pub file: Option<String>,
    /// What is wrong and what to do.
    pub reason: String,
}

/// The parsed file: the label of each listed image (with its line), and the problems.
#[derive(Debug, Default)]
pub struct Places {
    /// Image file name → (label, line).
    pub labels: HashMap<String, (String, usize)>,
    /// Lines left out, and why.
    pub problems: Vec<PlacesProblem>,
    /// Images whose lines disagree about the label: they get no label at all.
    pub conflicting: HashMap<String, Vec<usize>>,
}

/// Whether a label looks like a COLD room label: an upper-case code, a dash, the part letter (`CR-A`,
/// `2PO1-A`, `LAB-B`).
pub fn looks_like_label(label: &str) -> bool {
    let Some((code, part)) = label.rsplit_once('-') else {
        return false;
    };
    !code.is_empty()
        && code
            .bytes()
            .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'-')
        && code.bytes().any(|b| b.is_ascii_uppercase())
        && part.len() == 1
        && part.bytes().all(|b| b.is_ascii_uppercase())
}

/// A hint for the paper's typo (a digit 0 for the letter O, as in `1P0-A`).
fn zero_for_o_hint(label: &str) -> Option<String> {
    let fixed = label.replace('0', "O");
    (fixed != label && crate::cold::FREIBURG_A_ROOMS.contains(&fixed.as_str())).then_some(fixed)
}

/// Parses places.lst text. CRLF line endings and blank lines are accepted.
pub fn parse(text: &str) -> Places {
    let mut places = Places::default();
    for (i, raw) in text.split('\n').enumerate() {
        let line = i + 1;
        let content = raw.strip_suffix('\r').unwrap_or(raw);
        let fields: Vec<&str> = content.split_whitespace().collect();
        match fields[..] {
            [] => {}
            [file, label] => {
                let typo = zero_for_o_hint(label);
                if typo.is_some() || !looks_like_label(label) {
                    let hint = typo
                        .map(|f| format!(" — did you mean `{f}` (the letter O, not zero)?"))
                        .unwrap_or_else(|| " (expected a code, a dash and the part letter, e.g. CR-A)".into());
                    places.problems.push(PlacesProblem {
                        line,
                        file: Some(file.to_string()),
                        reason: format!("places.lst line {line}: label `{label}` does not look like a COLD room label{hint}"),
                    });
                    continue;
                }
                match places.labels.get(file) {
                    Some((first, first_line)) if first == label => places.problems.push(PlacesProblem {
                        line,
                        file: Some(file.to_string()),
                        reason: format!("places.lst line {line}: duplicate entry for {file} (first on line {first_line}); the first is used"),
                    }),
                    Some((_, first_line)) => {
                        let first_line = *first_line;
                        places.conflicting.entry(file.to_string()).or_insert_with(|| vec![first_line]).push(line);
                    }
                    None => {
                        places.labels.insert(file.to_string(), (label.to_string(), line));
                    }
                }
            }
            _ => places.problems.push(PlacesProblem {
                line,
                file: fields.first().map(|f| f.to_string()),
                reason: format!(
                    "places.lst line {line}: expected `<image file name> <room label>`, found {} field{}: `{}`",
                    fields.len(),
                    if fields.len() == 1 { "" } else { "s" },
                    content.trim()
                ),
            }),
        }
    }
    for file in places.conflicting.keys() {
        places.labels.remove(file);
    }
    places
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lines_with_crlf_and_blanks() {
        let p = parse("a.jpeg CR-A\r\n\r\nb.jpeg 2PO1-A\r\n");
        assert_eq!(p.labels["a.jpeg"], ("CR-A".to_string(), 1));
        assert_eq!(p.labels["b.jpeg"].0, "2PO1-A");
        assert!(p.problems.is_empty());
    }

    #[test]
    fn reports_bad_lines_labels_duplicates_and_conflicts() {
        let p = parse(
            "a.jpeg\nb.jpeg CR-A extra\nc.jpeg 1P0-A\nd.jpeg kitchen\ne.jpeg CR-A\ne.jpeg CR-A\nf.jpeg CR-A\nf.jpeg KT-A\n",
        );
        let reasons: Vec<&str> = p.problems.iter().map(|x| x.reason.as_str()).collect();
        assert!(
            reasons[0].contains("line 1") && reasons[0].contains("found 1 field:"),
            "{reasons:?}"
        );
        assert!(reasons[1].contains("found 3 fields"));
        assert!(reasons[2].contains("did you mean `1PO-A`"));
        assert!(reasons[3].contains("`kitchen`"));
        assert!(reasons[4].contains("duplicate entry") && reasons[4].contains("first on line 5"));
        assert_eq!(p.conflicting["f.jpeg"], vec![7, 8]);
        assert!(!p.labels.contains_key("f.jpeg"));
        assert_eq!(p.labels.len(), 1, "only e.jpeg keeps a label");
    }

    #[test]
    fn label_shapes() {
        for ok in ["CR-A", "2PO1-A", "LAB-B", "1PO-A", "CNR-B"] {
            assert!(looks_like_label(ok), "{ok}");
        }
        for bad in ["cr-a", "CR", "CR-AB", "-A", "12-A", "CR_A", ""] {
            assert!(!looks_like_label(bad), "{bad}");
        }
    }
}
