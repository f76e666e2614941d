//! The library's modules depend on each other one way: the order drawn in docs/architecture.md
//! ("Dependency order"), where a module may use only modules on earlier lines. This test lists every
//! `crate::` path in the library's code (comments aside) and checks each edge against that order, and
//! that every module of `src/lib.rs` is placed in it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The drawn order: each module's line (0 for the first).
fn drawn_order() -> BTreeMap<String, usize> {
    let doc = std::fs::read_to_string(Path::new(ROOT).join("docs/architecture.md")).unwrap();
    let start = doc
        .find("<!-- dependency order: begin -->")
        .expect("docs/architecture.md has no dependency order block");
    let end = doc[start..]
        .find("<!-- dependency order: end -->")
        .expect("the dependency order block is not closed")
        + start;
    let block = &doc[start..end];
    let mut order = BTreeMap::new();
    let lines = block
        .lines()
        .filter(|l| l.trim_start().starts_with(|c: char| c.is_ascii_digit()));
    for (line, text) in lines.enumerate() {
        // "3. jpeg · draw · manifest — what the line holds"
        let names = text.split_once('.').unwrap().1;
        let names = names.split('—').next().unwrap();
        for name in names.split('·') {
            let name = name.trim().trim_matches('`');
            assert!(
                order.insert(name.to_string(), line).is_none(),
                "{name} is drawn twice"
            );
        }
    }
    order
}

/// The library's top-level modules, from `src/lib.rs`.
fn library_modules() -> BTreeSet<String> {
    let lib = std::fs::read_to_string(Path::new(ROOT).join("src/lib.rs")).unwrap();
    lib.lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|m| m.trim_end_matches(';').to_string())
        .collect()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level modules a piece of code names through `crate::` (`crate::a::b`, `crate::{a, b::c}`);
/// the crate root's re-exports `Error` and `Result` are the `error` module's.
fn used_modules(code: &str) -> BTreeSet<String> {
    let mut used = BTreeSet::new();
    let mut rest = code;
    while let Some(at) = rest.find("crate::") {
        rest = &rest[at + "crate::".len()..];
        let names: Vec<String> = if let Some(group) = rest.strip_prefix('{') {
            // The names at the group's top level: `{a, b::{c, d}, e}` → a, b, e.
            let (mut depth, mut item, mut items) = (1, String::new(), Vec::new());
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 1 => items.push(std::mem::take(&mut item)),
                    _ if depth == 1 => item.push(c),
                    _ => {}
                }
                if depth == 0 {
                    break;
                }
            }
            items.push(item);
            items
        } else {
            vec![rest.to_string()]
        };
        for name in names {
            let name: String = name
                .trim()
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            let module = match name.as_str() {
                "Error" | "Result" => "error".to_string(),
                _ => name,
            };
            if !module.is_empty() {
                used.insert(module);
            }
        }
    }
    used
}

#[test]
fn library_modules_depend_on_each_other_one_way() {
    let order = drawn_order();
    let modules = library_modules();
    let undrawn: Vec<_> = modules.iter().filter(|m| !order.contains_key(*m)).collect();
    assert!(
        undrawn.is_empty(),
        "docs/architecture.md's dependency order does not place {undrawn:?}"
    );
    let gone: Vec<_> = order.keys().filter(|m| !modules.contains(*m)).collect();
    assert!(
        gone.is_empty(),
        "the dependency order names {gone:?}, which src/lib.rs does not have"
    );
    let src = Path::new(ROOT).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut wrong = Vec::new();
    for file in files {
        let rel = file.strip_prefix(&src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        let top = top.trim_end_matches(".rs").to_string();
        let Some(&line) = order.get(&top) else {
            continue; // lib.rs, and the binary: main.rs, cli/, cmd/
        };
        let text = std::fs::read_to_string(&file).unwrap();
        let code: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        for used in used_modules(&code) {
            if used == top {
                continue;
            }
            match order.get(&used) {
                Some(&at) if at < line => {}
                Some(_) => wrong.push(format!("{} uses {used}", rel.display())),
                None => wrong.push(format!("{} uses {used}, which is not drawn", rel.display())),
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "against docs/architecture.md's dependency order (a module uses only modules on earlier \
         lines):\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_path_reader_sees_groups_and_re_exports() {
    let used = used_modules(
        "use crate::{files, seed::{rng, derive}, Result};\nlet x = crate::plot::draw(a);",
    );
    let want: BTreeSet<String> = ["files", "seed", "error", "plot"].map(String::from).into();
    assert_eq!(used, want);
}
