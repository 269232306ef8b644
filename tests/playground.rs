//! The playground page at `/`, its script and style, and the embedded examples
//! (`/v1/examples`, `/v1/examples/{name}`), through the router.

use std::path::Path;

use axum::http::StatusCode;

use crate::support::send;

#[tokio::test]
async fn index_is_html_with_its_script_and_style() {
    let r = send("GET", "/", "", None).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(
        r.content_type.starts_with("text/html"),
        "{}",
        r.content_type
    );
    assert!(r.body.contains(r#"<script src="/playground/app.js""#));
    assert!(r.body.contains(r#"href="/playground/style.css""#));
    // No inline scripts or styles: the page CSP allows only its own files.
    assert!(
        !r.body.contains("<script>") && !r.body.contains("<style") && !r.body.contains("style=")
    );
}

#[tokio::test]
async fn script_and_style_have_their_content_types() {
    let js = send("GET", "/playground/app.js", "", None).await;
    assert_eq!(js.status, StatusCode::OK);
    assert!(
        js.content_type.starts_with("text/javascript"),
        "{}",
        js.content_type
    );
    assert!(js.body.contains("/v1/examples"));
    let css = send("GET", "/playground/style.css", "", None).await;
    assert_eq!(css.status, StatusCode::OK);
    assert!(
        css.content_type.starts_with("text/css"),
        "{}",
        css.content_type
    );
}

fn files_on_disk() -> Vec<String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json"))
        .collect();
    names.sort();
    names
}

#[tokio::test]
async fn examples_lists_every_file_with_a_known_endpoint() {
    let r = send("GET", "/v1/examples", "", None).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.content_type.starts_with("application/json"));
    let list = r.json();
    let list = list.as_array().unwrap();
    let names: Vec<&str> = list.iter().map(|e| e["name"].as_str().unwrap()).collect();
    assert_eq!(names, files_on_disk(), "every file in examples/, sorted");
    let known: Vec<&str> = tiptrack::http::ENDPOINTS.iter().map(|(n, _)| *n).collect();
    for e in list {
        let endpoint = e["endpoint"].as_str().unwrap();
        assert!(known.contains(&endpoint), "{e}: endpoint not in ENDPOINTS");
    }
}

#[tokio::test]
async fn each_example_is_the_file_on_disk() {
    for name in files_on_disk() {
        let r = send("GET", &format!("/v1/examples/{name}"), "", None).await;
        assert_eq!(r.status, StatusCode::OK, "{name}");
        assert!(r.content_type.starts_with("application/json"), "{name}");
        let disk = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("examples")
                .join(&name),
        )
        .unwrap();
        assert_eq!(r.body, disk, "{name}");
    }
}

#[tokio::test]
async fn unknown_example_is_a_problem_404() {
    let r = send("GET", "/v1/examples/no-such-example.json", "", None).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);
    assert_eq!(r.content_type, "application/problem+json");
    assert_eq!(r.json()["status"], 404);
}
