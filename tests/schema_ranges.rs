//! Issue 10: the request schemas of `/v1/mpc/simulate`, `/v1/mpc/design` and `/v1/cspr/simulate`
//! state the ranges validation enforces. Every `minimum`, `exclusiveMinimum`, `maximum`,
//! `exclusiveMaximum`, `minItems` and `maxItems` reachable from a request schema is read from the
//! published document and tried on a request that reaches it: a value just outside is a 422 at
//! that field, one just inside is not refused for that field (it may be refused elsewhere, or
//! stopped by the time limit). A second walk of the schema alone checks that every stated range
//! was tried.

use std::collections::BTreeSet;
use std::time::Duration;

use axum::http::StatusCode;
use serde_json::{json, Value};

use crate::support::*;

/// A stated range at a field of a request.
#[derive(Debug, Clone)]
struct Range {
    /// Where the schema states it (`#/components/schemas/...` and the path below).
    location: String,
    /// JSON pointer of the field in the request.
    pointer: String,
    /// The keyword and its bound.
    keyword: &'static str,
    bound: f64,
    integer: bool,
}

const KEYWORDS: [&str; 6] = [
    "minimum",
    "exclusiveMinimum",
    "maximum",
    "exclusiveMaximum",
    "minItems",
    "maxItems",
];

/// Follow `$ref`s; the schema and its location.
fn resolve<'a>(doc: &'a Value, s: &'a Value, loc: String) -> (&'a Value, String) {
    match s.get("$ref").and_then(Value::as_str) {
        Some(r) => {
            let p = r.trim_start_matches('#');
            (doc.pointer(p).expect("dangling $ref"), r.to_string())
        }
        None => (s, loc),
    }
}

/// Whether `v` fits the oneOf branch `s` by its `kind` tag and its required properties.
fn fits(doc: &Value, s: &Value, v: &Value) -> bool {
    let (s, _) = resolve(doc, s, String::new());
    if let Some(parts) = s.get("allOf").and_then(Value::as_array) {
        return parts.iter().all(|p| fits(doc, p, v));
    }
    let Some(obj) = v.as_object() else {
        return s.get("type").and_then(Value::as_str) != Some("object");
    };
    let required = s["required"].as_array().cloned().unwrap_or_default();
    let tags_match = s["properties"]
        .as_object()
        .into_iter()
        .flatten()
        .all(|(name, p)| match p.get("enum").and_then(Value::as_array) {
            Some(e) if e.len() == 1 && p["type"] == "string" => obj.get(name) == Some(&e[0]),
            _ => true,
        });
    tags_match
        && required
            .iter()
            .all(|r| obj.contains_key(r.as_str().unwrap()))
}

/// The ranges stated at one (resolved) schema.
fn stated(s: &Value, loc: &str, pointer: &str, out: &mut Vec<Range>) {
    let ty = s.get("type");
    let integer = ty == Some(&json!("integer"))
        || ty
            .and_then(Value::as_array)
            .is_some_and(|t| t.contains(&json!("integer")));
    for k in KEYWORDS {
        if let Some(b) = s.get(k).and_then(Value::as_f64) {
            out.push(Range {
                location: loc.to_string(),
                pointer: pointer.to_string(),
                keyword: k,
                bound: b,
                integer,
            });
        }
    }
}

/// Walk schema `s` at `loc` with the request value `v` at `pointer` (`None`: the schema alone,
/// every branch and property), collecting the stated ranges. With a value, a property the value
/// lacks is collected when its own schema states a range (the test inserts it).
fn walk(
    doc: &Value,
    s: &Value,
    loc: String,
    v: Option<&Value>,
    pointer: &str,
    out: &mut Vec<Range>,
) {
    if loc.matches('/').count() > 40 {
        return;
    }
    let (s, loc) = resolve(doc, s, loc);
    stated(s, &loc, pointer, out);
    if let Some(parts) = s.get("allOf").and_then(Value::as_array) {
        for (i, p) in parts.iter().enumerate() {
            walk(doc, p, format!("{loc}/allOf/{i}"), v, pointer, out);
        }
    }
    if let Some(branches) = s.get("oneOf").and_then(Value::as_array) {
        for (i, b) in branches.iter().enumerate() {
            if v.is_none_or(|v| fits(doc, b, v)) {
                walk(doc, b, format!("{loc}/oneOf/{i}"), v, pointer, out);
                if v.is_some() {
                    break;
                }
            }
        }
    }
    if let Some(props) = s.get("properties").and_then(Value::as_object) {
        for (name, p) in props {
            let child = format!("{pointer}/{name}");
            let ploc = format!("{loc}/properties/{name}");
            match v {
                None => walk(doc, p, ploc, None, &child, out),
                Some(v) => match v.get(name) {
                    Some(c) if !c.is_null() => walk(doc, p, ploc, Some(c), &child, out),
                    _ => {
                        let (p, ploc) = resolve(doc, p, ploc);
                        if p.get("properties").is_none() && p.get("oneOf").is_none() {
                            stated(p, &ploc, &child, out);
                        }
                    }
                },
            }
        }
    }
    if let Some(items) = s.get("items") {
        match v.and_then(Value::as_array) {
            None if v.is_none() => walk(doc, items, format!("{loc}/items"), None, pointer, out),
            Some(a) => {
                for (i, e) in a.iter().enumerate() {
                    let child = format!("{pointer}/{i}");
                    walk(doc, items, format!("{loc}/items"), Some(e), &child, out);
                }
            }
            None => {}
        }
    }
}

/// The request schema of a POST operation.
fn request_schema<'a>(doc: &'a Value, path: &str) -> &'a Value {
    &doc["paths"][path]["post"]["requestBody"]["content"]["application/json"]["schema"]
}

/// `body` with the value at `pointer` (its parent must exist) set to `value`.
fn with(body: &Value, pointer: &str, value: Value) -> Value {
    let mut b = body.clone();
    let (parent, name) = pointer.rsplit_once('/').unwrap();
    match b.pointer_mut(parent).unwrap() {
        Value::Object(o) => {
            o.insert(name.to_string(), value);
        }
        Value::Array(a) => a[name.parse::<usize>().unwrap()] = value,
        other => panic!("{parent} is {other}"),
    }
    b
}

/// An array of `n` entries made of the entries of `a` (the last one repeated).
fn resized(a: &[Value], n: usize) -> Value {
    let last = a.last().cloned().unwrap_or(json!(0.0));
    Value::Array(
        (0..n)
            .map(|i| a.get(i).cloned().unwrap_or(last.clone()))
            .collect(),
    )
}

/// The values just outside and just inside the range, given the current value.
fn outside_inside(r: &Range, current: Option<&Value>) -> (Value, Value) {
    let num = |x: f64| {
        if r.integer {
            json!(x as i64)
        } else {
            json!(x)
        }
    };
    let (out, inside) = if r.integer {
        (1.0, 1.0)
    } else {
        (1e-9 * r.bound.abs().max(1.0), 1e-3 * r.bound.abs().max(1.0))
    };
    let b = r.bound;
    match r.keyword {
        "minimum" => (num(b - out), num(b)),
        "exclusiveMinimum" => (num(b), num(b + inside)),
        "maximum" => (num(b + out), num(b)),
        "exclusiveMaximum" => (num(b), num(b - inside)),
        "minItems" | "maxItems" => {
            let a = current
                .and_then(Value::as_array)
                .cloned()
                .unwrap_or_default();
            let n = b as usize;
            if r.keyword == "minItems" {
                (resized(&a, n.saturating_sub(1)), resized(&a, n))
            } else {
                (resized(&a, n + 1), resized(&a, n))
            }
        }
        _ => unreachable!(),
    }
}

/// Whether `r` is a 422 at `pointer` (or, with `below`, at one of its entries: a wrong length
/// of a fixed-size array is reported where the parser stopped).
fn names_the_field(r: &Reply, pointer: &str, below: bool) -> bool {
    r.status == StatusCode::UNPROCESSABLE_ENTITY
        && r.pointers()
            .iter()
            .any(|p| p == pointer || below && p.starts_with(&format!("{pointer}/")))
}

/// Ranges whose "just inside" the endpoint refuses for a reason the schema cannot state.
fn known_tighter(path: &str, r: &Range) -> bool {
    // one linear-plant schema for /v1/feedforward (200 degrees of freedom) and /v1/mpc (50)
    path.starts_with("/v1/mpc/") && r.pointer == "/plant/mass" && r.keyword == "maxItems"
}

/// Try every range reachable from the requests of `path`; return the locations tried.
async fn try_ranges(doc: &Value, path: &str, bases: &[(&str, Value)]) -> BTreeSet<String> {
    let config = tiptrack::http::Config {
        time_limit: Duration::from_millis(300),
        ..tiptrack::http::Config::default()
    };
    let mut tried = BTreeSet::new();
    let mut failures = Vec::new();
    for (name, base) in bases {
        let mut ranges = Vec::new();
        walk(
            doc,
            request_schema(doc, path),
            String::new(),
            Some(base),
            "",
            &mut ranges,
        );
        for r in ranges {
            let key = format!("{} {}", r.location, r.keyword);
            let current = base.pointer(&r.pointer);
            let items = r.keyword.ends_with("Items");
            if r.pointer.is_empty()
                || tried.contains(&key)
                || (items && !current.is_some_and(Value::is_array))
            {
                continue;
            }
            tried.insert(key);
            let (outside, inside) = outside_inside(&r, current);
            let send = |body: Value| {
                let app = tiptrack::http::app_with(config.clone());
                async move { send_to(app, "POST", path, body.to_string(), None).await }
            };
            let o = send(with(base, &r.pointer, outside.clone())).await;
            if !names_the_field(&o, &r.pointer, true) {
                failures.push(format!(
                    "{name}: {} {} {}: outside value {outside} answered {} {}",
                    r.pointer, r.keyword, r.bound, o.status, o.body
                ));
            }
            let i = send(with(base, &r.pointer, inside.clone())).await;
            if i.status.is_server_error() && i.status != StatusCode::SERVICE_UNAVAILABLE
                || (!known_tighter(path, &r) && names_the_field(&i, &r.pointer, false))
            {
                failures.push(format!(
                    "{name}: {} {} {}: inside value {inside} answered {} {}",
                    r.pointer, r.keyword, r.bound, i.status, i.body
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    tried
}

/// Every range the schema of `path` states, by location.
fn all_ranges(doc: &Value, path: &str) -> BTreeSet<String> {
    let mut ranges = Vec::new();
    walk(
        doc,
        request_schema(doc, path),
        String::new(),
        None,
        "",
        &mut ranges,
    );
    ranges
        .into_iter()
        .filter(|r| !r.pointer.is_empty())
        .map(|r| format!("{} {}", r.location, r.keyword))
        .collect()
}

fn document() -> Value {
    serde_json::to_value(tiptrack::http::openapi()).unwrap()
}

fn assert_covered(doc: &Value, paths: &[&str], tried: &BTreeSet<String>, at_least: usize) {
    let stated: BTreeSet<String> = paths.iter().flat_map(|p| all_ranges(doc, p)).collect();
    let missing: Vec<_> = stated.difference(tried).collect();
    assert!(missing.is_empty(), "stated but not tried: {missing:#?}");
    assert!(
        stated.len() >= at_least,
        "only {} ranges stated",
        stated.len()
    );
}

/// An MPC request that reaches every optional object (sensors, actuator, soft bounds, rank).
fn mpc_arm_full() -> Value {
    let mut b = example("mpc-simulate-fig10-1s.json");
    b["plant"] = json!({"kind": "two_link_arm"});
    b["controller"]["output_bounds"] =
        json!({"min": [-0.05], "max": [0.05], "soft": {"l1": 1.0, "l2": 10.0}});
    b["controller"]["rank"] = json!(2);
    b["simulation"]["actuator"] = json!({"bandwidth": 50.0});
    b["simulation"]["sensors"] = json!({"counts_per_revolution": [2000, 2000]});
    b
}

#[tokio::test]
async fn mpc_schemas_state_the_ranges_validation_enforces() {
    let doc = document();
    let mut tried = try_ranges(
        &doc,
        "/v1/mpc/simulate",
        &[
            ("arm", mpc_arm_full()),
            ("linear", example("mpc-simulate-linear-constrained.json")),
        ],
    )
    .await;
    tried.extend(
        try_ranges(
            &doc,
            "/v1/mpc/design",
            &[
                ("arm", example("mpc-design-arm-erd.json")),
                ("linear", example("mpc-design-linear-constrained.json")),
            ],
        )
        .await,
    );
    assert_covered(&doc, &["/v1/mpc/simulate", "/v1/mpc/design"], &tried, 30);
}

#[tokio::test]
async fn cspr_schema_states_the_ranges_validation_enforces() {
    let doc = document();
    let mut full = example("cspr-simulate-test3-spiral.json");
    full["robot"] = json!({"frame_height": 1.95,
        "anchors": [[-0.89, 0.845, 0.0], [0.89, 0.845, 0.0], [0.0, -0.845, 0.0]]});
    full["controller"]["motor_envelope"] =
        json!({"peak_torque": 8.0, "base_speed": 100.0, "max_speed": 300.0});
    full["controller"]["formulation"] = json!("erd");
    full["sensors"] = json!({"torque_constant": 0.1});
    full["cables"]["models"] = json!(["rigid"]);
    let samples = json!({
        "path": {"kind": "samples", "step": 0.01,
                 "x": [0.0, 0.0, 0.0], "y": [0.3, 0.3, 0.3], "z": [-1.0, -1.0, -1.0]},
        "timing": {"start": 0.1, "hold": 0.1},
        "cables": {"models": ["rigid"]}
    });
    let tried = try_ranges(
        &doc,
        "/v1/cspr/simulate",
        &[
            ("spiral", full),
            ("polyline", example("cspr-simulate-test2-triangle.json")),
            ("samples", samples),
        ],
    )
    .await;
    assert_covered(&doc, &["/v1/cspr/simulate"], &tried, 30);
}
