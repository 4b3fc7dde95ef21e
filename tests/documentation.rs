//! The documentation holds together: `docs/` builds with mdBook (installed by set-up from
//! crates.io) and no link in the built book points at a page or an anchor that is not there;
//! the Markdown pages outside the book (README, ARCHITECTURE, CHANGELOG, tests/README) link only
//! to files and headings that exist.

use std::collections::{BTreeSet, HashMap};
use std::path::{Component, Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// The mdBook set-up installed (`target/tools/bin/mdbook`), else `$MDBOOK`, else one on PATH.
fn mdbook() -> PathBuf {
    let installed = root().join("target/tools/bin/mdbook");
    if installed.exists() {
        return installed;
    }
    std::env::var_os("MDBOOK").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("mdbook"))
}

/// The values of every `attr="…"` in an HTML page.
fn attribute_values<'a>(html: &'a str, attr: &str) -> Vec<&'a str> {
    let marker = format!(" {attr}=\"");
    html.match_indices(&marker)
        .filter_map(|(i, _)| {
            let rest = &html[i + marker.len()..];
            rest.find('"').map(|end| &rest[..end])
        })
        .collect()
}

/// `path` made plain (`a/./b/../c` → `a/c`), or None if it climbs out of where it started.
fn normalise(path: &Path) -> Option<PathBuf> {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::ParentDir => {
                if !out.pop() {
                    return None;
                }
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    Some(out)
}

/// Every broken link of the built book at `book`: a relative `href` or `src` to a file the build
/// did not write (or outside the book), or a `#fragment` no element of its page has as `id`.
fn broken_links(book: &Path) -> Vec<String> {
    let mut pages = Vec::new();
    let mut stack = vec![book.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "html") && !path.ends_with("404.html") {
                // (404.html is mdBook's own page, its links made absolute by `<base href="/">`.)
                pages.push(path);
            }
        }
    }
    assert!(pages.len() >= 10, "the book has only {} pages: {pages:?}", pages.len());
    // Each page's ids, read once (print.html alone links to its own anchors thousands of times).
    let mut ids: HashMap<PathBuf, BTreeSet<String>> = HashMap::new();
    let mut broken = Vec::new();
    for page in &pages {
        let html = std::fs::read_to_string(page).unwrap();
        let here = page.strip_prefix(book).unwrap();
        for link in attribute_values(&html, "href").into_iter().chain(attribute_values(&html, "src")) {
            if link.is_empty() || link.contains("://") || link.starts_with("mailto:") || link.starts_with("//") {
                continue;
            }
            let (file, fragment) = match link.split_once('#') {
                Some((f, frag)) => (f, Some(frag)),
                None => (link, None),
            };
            let file = file.split('?').next().unwrap();
            let target =
                if file.is_empty() { Some(here.to_path_buf()) } else { normalise(&here.parent().unwrap().join(file)) };
            let Some(target) = target.filter(|t| book.join(t).is_file()) else {
                broken.push(format!("{}: {link} is not in the book", here.display()));
                continue;
            };
            if let Some(fragment) = fragment.filter(|f| !f.is_empty()) {
                let page_ids = ids.entry(target.clone()).or_insert_with(|| {
                    let html = std::fs::read_to_string(book.join(&target)).unwrap();
                    attribute_values(&html, "id").into_iter().map(str::to_string).collect()
                });
                if !page_ids.contains(fragment) {
                    broken.push(format!("{}: {link}: no #{fragment} in {}", here.display(), target.display()));
                }
            }
        }
    }
    broken
}

#[test]
fn the_book_builds_with_no_broken_link() {
    let out = std::env::temp_dir().join(format!("terrain_nav_book_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let built = Command::new(mdbook())
        .arg("build")
        .arg(root().join("docs"))
        .arg("--dest-dir")
        .arg(&out)
        .output()
        .unwrap_or_else(|e| panic!("mdbook ({}) does not run ({e}): scripts/setup.sh installs it", mdbook().display()));
    let log = String::from_utf8_lossy(&built.stderr).to_string() + &String::from_utf8_lossy(&built.stdout);
    assert!(built.status.success(), "mdbook build failed:\n{log}");
    assert!(!log.contains("WARN") && !log.contains("ERROR"), "mdbook build warned:\n{log}");
    // Every page of docs/ is in the book (mdBook leaves a page SUMMARY.md does not name unbuilt).
    for entry in std::fs::read_dir(root().join("docs")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if let Some(stem) = name.strip_suffix(".md").filter(|s| *s != "SUMMARY") {
            assert!(out.join(format!("{stem}.html")).is_file(), "docs/{name} is not in docs/SUMMARY.md");
        }
    }
    let broken = broken_links(&out);
    assert!(broken.is_empty(), "{} broken links in the book:\n{}", broken.len(), broken.join("\n"));
    // The checker itself finds what is broken.
    let page = out.join("introduction.html");
    let html = std::fs::read_to_string(&page).unwrap();
    std::fs::write(&page, html + "<a href=\"nodes.html#no-such-heading\">x</a><a href=\"gone.html\">y</a>").unwrap();
    assert_eq!(broken_links(&out).len(), 2, "the checker must see a missing anchor and a missing page");
    let _ = std::fs::remove_dir_all(&out);
}

/// GitHub's anchor for a heading: lower case, punctuation but `-` and `_` dropped, spaces to `-`.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a Markdown page's headings (outside code blocks).
fn anchors(markdown: &str) -> BTreeSet<String> {
    let mut fenced = false;
    let mut out = BTreeSet::new();
    for line in markdown.lines() {
        if line.starts_with("```") {
            fenced = !fenced;
        } else if !fenced && line.starts_with('#') {
            out.insert(slug(line.trim_start_matches('#')));
        }
    }
    out
}

/// The `[text](target)` links of a Markdown page, outside code blocks and inline code.
fn markdown_links(markdown: &str) -> Vec<String> {
    let mut fenced = false;
    let mut links = Vec::new();
    for line in markdown.lines() {
        if line.starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // Inline code holds commands, not links: drop what lies between backticks.
        let prose: String = line.split('`').step_by(2).collect::<Vec<_>>().join(" ");
        for (i, _) in prose.match_indices("](") {
            let rest = &prose[i + 2..];
            if let Some(end) = rest.find(')') {
                links.push(rest[..end].split_whitespace().next().unwrap_or("").to_string());
            }
        }
    }
    links
}

#[test]
fn pages_outside_the_book_link_to_what_exists() {
    let mut broken = Vec::new();
    for page in ["README.md", "ARCHITECTURE.md", "CHANGELOG.md", "tests/README.md"] {
        let path = root().join(page);
        let text = std::fs::read_to_string(&path).unwrap();
        for link in markdown_links(&text) {
            if link.contains("://") || link.starts_with("mailto:") {
                continue;
            }
            let (file, fragment) = link.split_once('#').unwrap_or((&link, ""));
            let target = if file.is_empty() { path.clone() } else { path.parent().unwrap().join(file) };
            if !target.exists() {
                broken.push(format!("{page}: {link}: no such file"));
            } else if !fragment.is_empty()
                && target.extension().is_some_and(|e| e == "md")
                && !anchors(&std::fs::read_to_string(&target).unwrap()).contains(fragment)
            {
                broken.push(format!("{page}: {link}: no heading #{fragment}"));
            }
        }
    }
    assert!(broken.is_empty(), "{}", broken.join("\n"));
    // The checker's parts see what they must.
    assert_eq!(slug(" `terrain_perception` (one process)"), "terrain_perception-one-process");
    assert_eq!(markdown_links("see [a](docs/a.md#b) and `[c](d)`"), vec!["docs/a.md#b"]);
}
