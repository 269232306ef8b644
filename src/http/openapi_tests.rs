//! The published contract names every schema once: no two Rust types map to one OpenAPI component
//! (issue 10: `ImpulseWire` of the receptance and of the shaping families collided, and the map
//! kept one of them, so 200 responses of `/v1/shapers` violated the published schema).

use std::collections::BTreeMap;

use utoipa::openapi::schema::Schema;
use utoipa::openapi::RefOr;
use utoipa::{OpenApi, PartialSchema, ToSchema};

use super::openapi::{operations, ApiDoc};

/// Component names that two different schemas claim, with the JSON of each claim.
fn collisions(schemas: &[(String, RefOr<Schema>)]) -> BTreeMap<String, Vec<String>> {
    let mut by_name: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for (name, schema) in schemas {
        let json = serde_json::to_string(schema).unwrap_or_default();
        let seen = by_name.entry(name.clone()).or_default();
        if !seen.contains(&json) {
            seen.push(json);
        }
    }
    by_name.retain(|_, claims| claims.len() > 1);
    by_name
}

/// Every `(name, schema)` pair the document is built from, before the component map merges them.
fn all_schemas() -> Vec<(String, RefOr<Schema>)> {
    let mut all: Vec<(String, RefOr<Schema>)> = ApiDoc::openapi()
        .components
        .map(|c| c.schemas.into_iter().collect())
        .unwrap_or_default();
    for (schemas, _, _) in operations() {
        all.extend(schemas);
    }
    all
}

#[test]
fn no_two_types_share_a_component_name() {
    let all = all_schemas();
    assert!(all.len() > 50, "only {} schemas collected", all.len());
    let clashes = collisions(&all);
    assert!(
        clashes.is_empty(),
        "component names claimed by different schemas (give one a #[schema(as = ...)] name): {:?}",
        clashes.keys().collect::<Vec<_>>()
    );
    // Every collected name is a component of the published document, and every component was
    // collected (nothing is registered behind the operations' backs).
    let doc = super::openapi();
    let published: Vec<&String> = doc
        .components
        .as_ref()
        .map(|c| c.schemas.keys().collect())
        .unwrap_or_default();
    for (name, _) in &all {
        assert!(published.contains(&name), "{name} is not published");
    }
    let collected: Vec<&String> = all.iter().map(|(n, _)| n).collect();
    for name in published {
        assert!(
            collected.contains(&name),
            "{name} is published but not collected"
        );
    }
}

/// The check finds the class of defect it guards against: two types under one name.
#[test]
fn the_collision_check_sees_two_types_under_one_name() {
    mod receptance_like {
        #[derive(utoipa::ToSchema)]
        #[schema(as = ImpulseLike)]
        #[allow(dead_code)]
        pub struct Impulse {
            pub time: f64,
            pub amplitude: f64,
        }
    }
    mod shaping_like {
        #[derive(utoipa::ToSchema)]
        #[schema(as = ImpulseLike)]
        #[allow(dead_code)]
        pub struct Impulse {
            pub t: f64,
        }
    }
    let schemas = vec![
        (
            receptance_like::Impulse::name().into_owned(),
            receptance_like::Impulse::schema(),
        ),
        (
            shaping_like::Impulse::name().into_owned(),
            shaping_like::Impulse::schema(),
        ),
        // The same type twice (two operations sharing it) is not a collision.
        (
            shaping_like::Impulse::name().into_owned(),
            shaping_like::Impulse::schema(),
        ),
    ];
    let clashes = collisions(&schemas);
    assert_eq!(clashes.keys().collect::<Vec<_>>(), vec!["ImpulseLike"]);
    assert_eq!(clashes["ImpulseLike"].len(), 2);
}
