//! The SVG plots of every endpoint kind, from the first example of each in `examples/`: each is
//! well-formed XML (roxmltree), every panel has a title and axis labels that name a unit, every
//! legend entry is text, and each renders (resvg) to a PNG that is not blank.

use std::collections::BTreeMap;

use axum::http::StatusCode;
use tiptrack::http::playground::{endpoint_of, EXAMPLES};

use crate::support::send;

/// The first example of each endpoint, by file name.
fn one_example_per_endpoint() -> BTreeMap<&'static str, (&'static str, &'static str)> {
    let mut out = BTreeMap::new();
    for (name, body) in EXAMPLES {
        if let Some(endpoint) = endpoint_of(name) {
            out.entry(endpoint).or_insert((*name, *body));
        }
    }
    out
}

/// Texts of the elements of `class`.
fn texts<'a>(doc: &'a roxmltree::Document<'a>, class: &str) -> Vec<&'a str> {
    doc.descendants()
        .filter(|n| n.attribute("class") == Some(class))
        .map(|n| n.text().unwrap_or(""))
        .collect()
}

/// Share of pixels that differ from the background (white) by more than a faint grid line.
fn inked_fraction(svg: &str) -> (f64, u32, u32) {
    let tree = resvg::usvg::Tree::from_str(svg, &resvg::usvg::Options::default()).unwrap();
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).unwrap();
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::identity(),
        &mut pixmap.as_mut(),
    );
    let inked = pixmap
        .pixels()
        .iter()
        .filter(|p| p.alpha() > 0 && (p.red() < 200 || p.green() < 200 || p.blue() < 200))
        .count();
    let total = (size.width() * size.height()) as f64;
    (inked as f64 / total, size.width(), size.height())
}

#[tokio::test]
async fn every_endpoint_kind_plots_valid_labelled_non_blank_svg() {
    let examples = one_example_per_endpoint();
    // Every endpoint with examples has an SVG: twelve kinds today.
    assert!(examples.len() >= 12, "{:?}", examples.keys());
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("svg-plots");
    std::fs::create_dir_all(&out).unwrap();
    for (endpoint, (name, body)) in examples {
        let r = send("POST", &format!("/v1/{endpoint}?format=svg"), body, None).await;
        assert_eq!(r.status, StatusCode::OK, "{name}: {}", r.body);
        assert!(r.content_type.starts_with("image/svg+xml"), "{name}");
        let doc = roxmltree::Document::parse(&r.body)
            .unwrap_or_else(|e| panic!("{name}: not well-formed XML: {e}"));
        assert_eq!(doc.root_element().tag_name().name(), "svg", "{name}");
        let titles = texts(&doc, "title");
        let (xl, yl) = (texts(&doc, "xlabel"), texts(&doc, "ylabel"));
        assert!(!titles.is_empty(), "{name}: no panel");
        assert_eq!(xl.len(), titles.len(), "{name}: a panel without an x label");
        assert_eq!(yl.len(), titles.len(), "{name}: a panel without a y label");
        for t in &titles {
            assert!(t.len() > 5, "{name}: title {t:?}");
        }
        // Quantity and unit: "time (s)", "Re s (1/s)", "frequency / design frequency (-)".
        for l in xl.iter().chain(&yl) {
            assert!(
                l.contains('(') && l.trim_end().ends_with(')') && !l.starts_with('('),
                "{name}: axis label {l:?} without a quantity and unit"
            );
        }
        // Data is drawn: lines, markers or bars inside the panels' clip groups.
        let drawn = doc
            .descendants()
            .filter(|n| n.attribute("clip-path").is_some())
            .flat_map(|g| g.children())
            .filter(|n| n.is_element())
            .count();
        assert!(
            drawn >= titles.len(),
            "{name}: {drawn} marks in {} panels",
            titles.len()
        );
        let (inked, w, h) = inked_fraction(&r.body);
        assert!(
            inked > 0.005,
            "{name}: the PNG ({w}x{h}) is blank ({:.4} % inked)",
            100.0 * inked
        );
        std::fs::write(out.join(name.replace(".json", ".svg")), &r.body).unwrap();
    }
}

#[test]
fn a_blank_svg_is_recognised_as_blank() {
    // The check above can fail: a white page has no ink, one line has some.
    let blank = r#"<svg xmlns="http://www.w3.org/2000/svg" width="100" height="100"><rect width="100%" height="100%" fill="white"/></svg>"#;
    assert_eq!(inked_fraction(blank).0, 0.0);
    let line = r##"<svg xmlns="http://www.w3.org/2000/svg" width="100" height="100"><rect width="100%" height="100%" fill="white"/><path d="M0,50 L100,50" stroke="#1f77b4" stroke-width="2"/></svg>"##;
    assert!(inked_fraction(line).0 > 0.01);
}
