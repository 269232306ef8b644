//! Parsing a request body into an endpoint's wire type, reporting every fault at once.
//!
//! serde stops at the first type error or missing field. A client fixing a request one field per
//! round trip is served badly, so on a data error the body is parsed as a JSON value and repaired
//! step by step: a field of the wrong type is removed (or, in an array, replaced), a missing field
//! gets a placeholder, each fault is recorded with its pointer, and deserialisation is tried again.
//! When the repaired value deserialises, the endpoint's own value checks ([`Endpoint::validate`])
//! run on it, so that `{"crane": {"cable_length": -1}}` reports the negative length beside the
//! missing `load_mass`. Faults at or under a placeholder are consequences of the repair and are
//! not reported. Repair is bounded ([`MAX_REPAIRS`]); what it cannot repair ends it, and what was
//! found so far is reported.

use serde_json::Value;

use super::{ApiError, Endpoint, Violation};

/// Most repair steps one request gets (each is one deserialisation of the value).
pub const MAX_REPAIRS: usize = 64;

/// Placeholders tried for a missing or mistyped field, in order.
fn candidate(i: usize) -> Option<Value> {
    Some(match i {
        // The empty string first: a missing enum tag then names its variants.
        0 => Value::from(""),
        1 => Value::from(1.0),
        2 => Value::Array(vec![]),
        3 => Value::Object(Default::default()),
        4 => Value::from(true),
        5 => Value::Null,
        // A pair (a planar point, `[x, y]` bounds), then a list of them.
        6 => serde_json::json!([1.0, 1.0]),
        7 => serde_json::json!([[1.0, 1.0], [2.0, 2.0]]),
        _ => return None,
    })
}

/// Parse `body` into `E::Request`. Syntax errors are [`ApiError::Malformed`] (400); well-formed
/// JSON of the wrong shape is [`ApiError::Invalid`] (422) with every fault found.
pub fn parse_request<E: Endpoint>(body: &[u8]) -> Result<E::Request, ApiError> {
    let mut de = serde_json::Deserializer::from_slice(body);
    let result: Result<E::Request, _> = serde_path_to_error::deserialize(&mut de);
    match result {
        Ok(v) => {
            de.end().map_err(|e| {
                ApiError::Malformed(Violation::new("", strip_position(&e.to_string())))
            })?;
            Ok(v)
        }
        Err(err) => {
            let pointer = path_to_pointer(err.path());
            let inner = err.into_inner();
            // serde_json reports a value of the wrong kind where an enum is expected (`"law": 7`)
            // as a syntax error; a body that is valid JSON is repaired like any wrong type.
            if inner.classify() == serde_json::error::Category::Syntax {
                if let Ok(value) = serde_json::from_slice::<Value>(body) {
                    return Err(ApiError::Invalid(collect::<E>(value)));
                }
            }
            if inner.classify() != serde_json::error::Category::Data {
                return Err(ApiError::Malformed(Violation::new(
                    pointer,
                    inner.to_string(),
                )));
            }
            // A type error can come before a syntax error later in the body: a body that is not
            // JSON at all is malformed (400), whatever its first field holds.
            let value: Value = serde_json::from_slice(body)
                .map_err(|syntax| ApiError::Malformed(Violation::new("", syntax.to_string())))?;
            Err(ApiError::Invalid(collect::<E>(value)))
        }
    }
}

/// Every fault of a well-formed body that does not deserialise (at least one).
fn collect<E: Endpoint>(mut value: Value) -> Vec<Violation> {
    if !value.is_object() {
        return vec![Violation::new("", "a request is a JSON object")];
    }
    let mut reported: Vec<Violation> = Vec::new();
    // Pointers whose value tiptrack put there, with the candidate in use.
    let mut placeholders: Vec<(String, usize)> = Vec::new();
    // Pointers whose value was removed.
    let mut removed: Vec<String> = Vec::new();
    for _ in 0..MAX_REPAIRS {
        let err = match serde_path_to_error::deserialize::<_, E::Request>(&value) {
            Ok(request) => {
                let repaired = |p: &str| {
                    placeholders.iter().any(|(q, _)| under(p, q))
                        || removed.iter().any(|q| under(p, q))
                };
                for v in E::validate(&request) {
                    if !repaired(&v.pointer) && !reported.contains(&v) {
                        reported.push(v);
                    }
                }
                break;
            }
            Err(err) => err,
        };
        let mut pointer = path_to_pointer(err.path());
        let message = err.into_inner().to_string();
        let missing = quoted_after(&message, "missing field `").map(str::to_owned);
        if let Some(name) = &missing {
            pointer = format!("{pointer}/{}", escape(name));
        }
        // A fault caused by a placeholder: fill what it lacks, or try its next candidate.
        // Internally tagged enums report their fields' faults at the enum, so a placeholder at or
        // below the fault is the likelier cause than one that contains it.
        let culprit = placeholders
            .iter()
            .rposition(|(p, k)| *k != usize::MAX && under(p, &pointer))
            .or_else(|| placeholders.iter().rposition(|(p, _)| under(&pointer, p)));
        if let Some(i) = culprit {
            if missing.is_some() && placeholders[i].0 != pointer && place(&mut value, &pointer, 0) {
                placeholders.push((pointer, 0));
                continue;
            }
            if let Some(variant) = quoted_after(&message, "expected one of `")
                .or_else(|| quoted_after(&message, "expected `"))
                .filter(|_| message.starts_with("unknown variant"))
            {
                // The empty-string placeholder at or below the fault is the tag: name a variant,
                // and leave the variant's other fields to the repair too.
                let tag = placeholders
                    .iter()
                    .rposition(|(p, k)| *k == 0 && under(p, &pointer));
                if let Some(j) = tag {
                    let tag_pointer = placeholders[j].0.clone();
                    if set(&mut value, &tag_pointer, Value::from(variant)) {
                        placeholders[j].1 = usize::MAX;
                        let scope = split(&tag_pointer).map_or(String::new(), |(p, _)| p.into());
                        placeholders.push((scope, usize::MAX));
                        continue;
                    }
                }
            }
            let (p, k) = &mut placeholders[i];
            *k = k.wrapping_add(1);
            if place(&mut value, p, *k) {
                continue;
            }
            break;
        }
        let unknown = quoted_after(&message, "unknown field `");
        if let Some(name) = unknown {
            let suffix = format!("/{}", escape(name));
            if !pointer.ends_with(&suffix) {
                pointer.push_str(&suffix);
            }
        }
        let violation = Violation::new(pointer.clone(), message);
        let seen = reported.iter().any(|v| v.pointer == pointer);
        if !seen {
            reported.push(violation);
        }
        let repaired = if missing.is_some() || seen {
            // Missing (or removed and then missing): give it a placeholder.
            place(&mut value, &pointer, 0) && {
                placeholders.push((pointer, 0));
                true
            }
        } else if remove(&mut value, &pointer) {
            removed.push(pointer);
            true
        } else {
            // An array element or the root: replace instead of removing.
            place(&mut value, &pointer, 0) && {
                placeholders.push((pointer, 0));
                true
            }
        };
        if !repaired {
            break;
        }
    }
    if reported.is_empty() {
        reported.push(Violation::new("", "the request does not match the schema"));
    }
    reported
}

/// Put placeholder candidate `k` at `pointer`; `false` if there is none or it cannot be put there.
fn place(value: &mut Value, pointer: &str, k: usize) -> bool {
    candidate(k).is_some_and(|c| set(value, pointer, c))
}

/// Whether `pointer` is `base` or below it.
fn under(pointer: &str, base: &str) -> bool {
    pointer == base
        || base.is_empty()
        || (pointer.starts_with(base) && pointer.as_bytes().get(base.len()) == Some(&b'/'))
}

/// The text between `prefix` and the next backtick.
fn quoted_after<'a>(message: &'a str, prefix: &str) -> Option<&'a str> {
    let start = message.find(prefix)? + prefix.len();
    let len = message[start..].find('`')?;
    Some(&message[start..start + len])
}

fn escape(key: &str) -> String {
    key.replace('~', "~0").replace('/', "~1")
}

fn unescape(token: &str) -> String {
    token.replace("~1", "/").replace("~0", "~")
}

/// Split a pointer into its parent and last token.
fn split(pointer: &str) -> Option<(&str, String)> {
    let i = pointer.rfind('/')?;
    Some((&pointer[..i], unescape(&pointer[i + 1..])))
}

/// Set the value at `pointer`, creating the last token in an object. `false` if impossible.
fn set(root: &mut Value, pointer: &str, v: Value) -> bool {
    let Some((parent, key)) = split(pointer) else {
        return false;
    };
    match root.pointer_mut(parent) {
        Some(Value::Object(map)) => {
            map.insert(key, v);
            true
        }
        Some(Value::Array(items)) => match key.parse::<usize>().ok().and_then(|i| items.get_mut(i))
        {
            Some(slot) => {
                *slot = v;
                true
            }
            None => false,
        },
        _ => false,
    }
}

/// Remove an object member. `false` if `pointer` is not one.
fn remove(root: &mut Value, pointer: &str) -> bool {
    let Some((parent, key)) = split(pointer) else {
        return false;
    };
    match root.pointer_mut(parent) {
        Some(Value::Object(map)) => map.remove(&key).is_some(),
        _ => false,
    }
}

pub(super) fn path_to_pointer(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut pointer = String::new();
    for seg in path.iter() {
        match seg {
            Segment::Seq { index } => pointer.push_str(&format!("/{index}")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                pointer.push('/');
                pointer.push_str(&escape(key));
            }
            Segment::Unknown => {}
        }
    }
    pointer
}

/// serde_json appends " at line L column C"; syntax errors keep it (it helps to find the typo).
fn strip_position(message: &str) -> String {
    message.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::Budget;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Crane {
        cable_length: f64,
        load_mass: f64,
        #[serde(default)]
        gravity: Option<f64>,
    }

    #[derive(Debug, Deserialize)]
    #[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
    #[allow(dead_code)]
    enum Path {
        Circle { radius: f64 },
        Polyline { points: Vec<[f64; 2]> },
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Req {
        crane: Crane,
        path: Path,
        step: f64,
        #[serde(default)]
        samples: Vec<f64>,
    }

    struct Toy;
    impl Endpoint for Toy {
        const NAME: &'static str = "toy";
        type Request = Req;
        type Response = ();
        fn compute(_: Req, _: &Budget) -> Result<(), ApiError> {
            Ok(())
        }
        fn validate(r: &Req) -> Vec<Violation> {
            let mut v = Vec::new();
            if r.crane.cable_length <= 0.0 {
                v.push(Violation::new("/crane/cable_length", "must be positive"));
            }
            if r.crane.load_mass <= 0.0 {
                v.push(Violation::new("/crane/load_mass", "must be positive"));
            }
            if r.step <= 0.0 {
                v.push(Violation::new("/step", "must be positive"));
            }
            v
        }
    }

    fn pointers(body: &str) -> Vec<String> {
        match parse_request::<Toy>(body.as_bytes()) {
            Err(ApiError::Invalid(v)) => v.into_iter().map(|v| v.pointer).collect(),
            other => panic!("{body}: {other:?}"),
        }
    }

    #[test]
    fn missing_fields_and_value_errors_are_reported_together() {
        // The issue's example: the missing fields and the negative length in one answer.
        let p = pointers(r#"{"crane": {"cable_length": -1}}"#);
        assert_eq!(
            p,
            ["/crane/load_mass", "/path", "/step", "/crane/cable_length"]
        );
    }

    #[test]
    fn type_errors_unknown_fields_and_value_errors_together() {
        let p = pointers(
            r#"{"crane": {"cable_length": "long", "load_mass": -2, "colour": 1},
                "path": {"kind": "circle", "radius": 1}, "step": 0, "samples": [1, "x", 3]}"#,
        );
        assert_eq!(
            p,
            [
                "/crane/cable_length",
                "/crane/colour",
                "/samples/1",
                "/crane/load_mass",
                "/step"
            ],
            "{p:?}"
        );
    }

    #[test]
    fn a_missing_tagged_enum_is_repaired_through_its_variants() {
        // `path` has no `kind`: reported once, and the value checks still run.
        let p =
            pointers(r#"{"crane": {"cable_length": 1, "load_mass": 1}, "path": {}, "step": -1}"#);
        assert_eq!(p, ["/path/kind", "/step"], "{p:?}");
        let p = pointers(
            r#"{"crane": {"cable_length": 1, "load_mass": 1}, "path": {"kind": "ellipse"}, "step": -1}"#,
        );
        assert_eq!(p[0], "/path/kind", "{p:?}");
    }

    #[test]
    fn syntax_errors_stay_400_and_good_bodies_parse() {
        assert!(matches!(
            parse_request::<Toy>(br#"{"crane": {"cable_length": "x"}, "#),
            Err(ApiError::Malformed(_))
        ));
        assert!(matches!(
            parse_request::<Toy>(b"{} trailing"),
            Err(ApiError::Malformed(_))
        ));
        assert!(parse_request::<Toy>(
            br#"{"crane": {"cable_length": 1, "load_mass": 1}, "path": {"kind": "circle", "radius": 1}, "step": 1}"#
        )
        .is_ok());
        // A body of the wrong type at the root: one violation, at the root.
        assert_eq!(pointers("[1, 2]"), [""]);
        assert_eq!(pointers("3"), [""]);
    }

    #[test]
    fn repair_is_bounded() {
        // 200 bad array elements: at most MAX_REPAIRS steps, every reported pointer real.
        let body = format!(
            r#"{{"crane": {{"cable_length": 1, "load_mass": 1}}, "path": {{"kind": "circle", "radius": 1}}, "step": 1, "samples": [{}]}}"#,
            vec!["\"x\""; 200].join(",")
        );
        let p = pointers(&body);
        assert!(!p.is_empty() && p.len() <= MAX_REPAIRS, "{}", p.len());
        assert!(p.iter().all(|p| p.starts_with("/samples/")));
    }
}
