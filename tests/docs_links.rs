//! The repository's documents hold together: every "ERRATA item N" that the code, the tests, the
//! benchmarks or the documents cite is an item of `docs/errata.md`, and every relative link in
//! `README.md` and `docs/` points at a file that exists (and, into the errata, at an item).

use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Files under `dir` (recursively) whose names end in one of `exts`.
fn files(dir: &Path, exts: &[&str], out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            files(&path, exts, out);
        } else if exts
            .iter()
            .any(|e| path.extension().and_then(|x| x.to_str()) == Some(*e))
        {
            out.push(path);
        }
    }
}

/// The item numbers `docs/errata.md` defines (`<a id="item-N"></a>`).
fn errata_items() -> Vec<u32> {
    let text = std::fs::read_to_string(root().join("docs/errata.md")).expect("docs/errata.md");
    text.match_indices("<a id=\"item-")
        .filter_map(|(i, m)| {
            let rest = &text[i + m.len()..];
            rest[..rest.find('"')?].parse().ok()
        })
        .collect()
}

/// The numbers cited as `ERRATA N` or `ERRATA item N` in `text`, with their line numbers.
fn citations(text: &str) -> Vec<(usize, u32)> {
    let mut found = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        for (i, m) in line.match_indices("ERRATA") {
            let rest = line[i + m.len()..].trim_start();
            let rest = rest.strip_prefix("item").unwrap_or(rest).trim_start();
            let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
            if let Ok(n) = digits.parse() {
                found.push((line_no + 1, n));
            }
        }
    }
    found
}

#[test]
fn citations_parse() {
    assert_eq!(
        citations("a (ERRATA item 12) b\nERRATA 3, ERRATA.md\n"),
        vec![(1, 12), (2, 3)]
    );
}

#[test]
fn every_errata_citation_is_an_item_of_docs_errata() {
    let items = errata_items();
    assert!(
        (1..=20).all(|n| items.contains(&n)),
        "docs/errata.md must keep items 1-20: {items:?}"
    );
    let mut sources = Vec::new();
    for dir in ["src", "tests", "benches", "docs"] {
        files(&root().join(dir), &["rs", "md"], &mut sources);
    }
    sources.push(root().join("README.md"));
    let mut cited = 0;
    let mut missing = Vec::new();
    for path in &sources {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        for (line, n) in citations(&text) {
            cited += 1;
            if !items.contains(&n) {
                let shown = path.strip_prefix(root()).unwrap_or(path).display();
                missing.push(format!("{shown}:{line}: ERRATA item {n}"));
            }
        }
    }
    assert!(cited > 0, "no citation found: the scan is broken");
    assert!(
        missing.is_empty(),
        "citations with no item in docs/errata.md:\n{}",
        missing.join("\n")
    );
}

/// The targets of the inline links `[text](target)` in a Markdown text.
fn links(text: &str) -> Vec<String> {
    text.match_indices("](")
        .filter_map(|(i, _)| {
            let rest = &text[i + 2..];
            Some(rest[..rest.find(')')?].to_string())
        })
        .collect()
}

#[test]
fn relative_links_in_the_documents_resolve() {
    let items = errata_items();
    let mut docs = vec![root().join("README.md")];
    files(&root().join("docs"), &["md"], &mut docs);
    assert!(docs.len() > 1, "docs/ has no documents");
    let mut broken = Vec::new();
    for doc in &docs {
        let text = std::fs::read_to_string(doc).expect("a document");
        let base = doc.parent().unwrap_or(root());
        for target in links(&text) {
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (file, anchor) = match target.split_once('#') {
                Some((f, a)) => (f, Some(a)),
                None => (target.as_str(), None),
            };
            let path = if file.is_empty() {
                doc.clone()
            } else {
                base.join(file)
            };
            let shown = doc.strip_prefix(root()).unwrap_or(doc).display();
            if !path.exists() {
                broken.push(format!("{shown}: {target} (no such file)"));
            } else if let Some(anchor) = anchor {
                let to_errata = path.file_name().and_then(|n| n.to_str()) == Some("errata.md");
                let item = anchor.strip_prefix("item-").and_then(|n| n.parse().ok());
                if to_errata && !item.is_some_and(|n: u32| items.contains(&n)) {
                    broken.push(format!("{shown}: {target} (no such item)"));
                }
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

/// The README shows one `curl` example for every endpoint the service has.
#[test]
fn the_readme_has_an_example_for_every_endpoint() {
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README.md");
    let curls: Vec<&str> = readme
        .lines()
        .filter(|l| l.trim_start().starts_with("curl "))
        .collect();
    for (name, _) in tiptrack::http::ENDPOINTS {
        let url = format!("localhost:8080/v1/{name} ");
        assert!(
            curls
                .iter()
                .any(|l| l.contains(&url) && l.contains("@examples/")),
            "README.md has no `curl ... {url}-d @examples/...` line for `{name}`"
        );
    }
}

/// Every `examples/NAME.json` that the README or a document names exists (placeholders with `...`
/// excepted).
#[test]
fn example_files_named_in_the_documents_exist() {
    let mut docs = vec![root().join("README.md")];
    files(&root().join("docs"), &["md"], &mut docs);
    let mut missing = Vec::new();
    let mut named = 0;
    for doc in &docs {
        let text = std::fs::read_to_string(doc).expect("a document");
        for (i, _) in text.match_indices("examples/") {
            let rest = &text[i + "examples/".len()..];
            let end = rest
                .find(|c: char| !(c.is_ascii_alphanumeric() || "-_.".contains(c)))
                .unwrap_or(rest.len());
            let name = &rest[..end];
            if !name.ends_with(".json") || name.contains("..") {
                continue;
            }
            named += 1;
            if !root().join("examples").join(name).is_file() {
                let shown = doc.strip_prefix(root()).unwrap_or(doc).display();
                missing.push(format!("{shown}: examples/{name}"));
            }
        }
    }
    assert!(named > 8, "the scan found only {named} example names");
    assert!(
        missing.is_empty(),
        "example files named but missing:\n{}",
        missing.join("\n")
    );
}
