//! The OpenAPI document: the operations and their schemas, completed with operation ids, the
//! named examples of `examples/` and a `servers` entry.

use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::{crane, cspr, feedforward, jobs, mpc, playground, receptance, shapers, studies};
use super::{AppState, FieldError, Problem, Readiness};
use super::{MAX_TRACKING_ERROR, VIOLATIONS, WARNINGS, WITHIN_LIMITS};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "tiptrack",
        description = "Offline trajectory planning for underactuated machines: the point that matters is the one that is not actuated (the swinging load, the flexible tip). Every result that claims to track a path is verified by simulating the true plant; `metrics` says what that simulation measured.\n\nErrors are RFC 9457 `application/problem+json` with a JSON pointer to each field at fault.",
        license(name = "MIT OR Apache-2.0")
    ),
    tags(
        (name = "crane", description = "Overhead crane motion planning (thesis Chapter 7)"),
        (name = "shaping", description = "Input shapers (ZV, ZVD, MZV, EI family) and their sensitivity"),
        (name = "feedforward", description = "Stable-inversion feedforward for underactuated plants (thesis Chapter 6)"),
        (name = "receptance", description = "Receptance-designed feedback gains for systems with time delay (thesis Chapter 3)"),
        (name = "mpc", description = "Model predictive control with embedded reference dynamics (thesis Chapter 2)"),
        (name = "cspr", description = "Cable-suspended parallel robot under MPC on the cable tensions (thesis Chapters 4-5)"),
        (name = "jobs", description = "Long computations as jobs: `Prefer: respond-async` on any computation, then poll `/v1/jobs/{id}`"),
        (name = "service", description = "Health and documentation")
    ),
    components(schemas(Problem, FieldError, Readiness, playground::ExampleInfo))
)]
pub(super) struct ApiDoc;

/// Every documented operation: its route, its handler and the schemas it brings (the unit test
/// of unique component names walks these before they are merged into one map).
pub(super) fn operations() -> Vec<utoipa_axum::router::UtoipaMethodRouter<AppState>> {
    vec![
        routes!(super::healthz),
        routes!(super::readyz),
        routes!(super::metrics_text),
        routes!(crane::plan),
        routes!(shapers::shapers),
        routes!(crane::shape),
        routes!(crane::compare),
        routes!(feedforward::feedforward),
        routes!(feedforward::robustness),
        routes!(studies::merge_studies),
        routes!(receptance::design),
        routes!(receptance::analyze),
        routes!(mpc::design_handler),
        routes!(mpc::simulate_handler),
        routes!(cspr::simulate_cspr),
        routes!(playground::list_examples),
        routes!(playground::get_example),
        routes!(jobs::get_job, jobs::delete_job),
        routes!(jobs::get_job_result),
    ]
}

pub(super) fn api_router() -> OpenApiRouter<AppState> {
    operations()
        .into_iter()
        .fold(OpenApiRouter::with_openapi(ApiDoc::openapi()), |r, op| {
            r.routes(op)
        })
}

/// The OpenAPI document (as served at `/openapi.json` and committed as `openapi/openapi.json`).
pub fn openapi() -> utoipa::openapi::OpenApi {
    documented(api_router().split_for_parts().1)
}

/// The generated document completed: operation ids that say what they do (`crane_plan`, from
/// the path), every request of `examples/` as a named example of its operation, the first of them
/// (by name) as the request schema's `example` (so that every schema example is a request the
/// tests answer with 200), and a `servers` entry (the default address of `tiptrack serve`).
pub(super) fn documented(mut doc: utoipa::openapi::OpenApi) -> utoipa::openapi::OpenApi {
    use utoipa::openapi::{example::ExampleBuilder, schema::Schema, server::Server, RefOr};
    let mut schema_examples: Vec<(String, serde_json::Value)> = Vec::new();
    for (path, item) in doc.paths.paths.iter_mut() {
        let Some(endpoint) = path.strip_prefix("/v1/") else {
            continue;
        };
        let id = endpoint.replace(['{', '}'], "").replace(['/', '-'], "_");
        if let Some(op) = item.get.as_mut() {
            op.operation_id = Some(format!("get_{id}"));
        }
        let Some(op) = item.post.as_mut() else {
            continue;
        };
        op.operation_id = Some(id);
        if VERDICT_ENDPOINTS.contains(&endpoint) {
            if let Some(RefOr::T(ok)) = op.responses.responses.get_mut("200") {
                ok.headers.extend(verdict_header_docs());
            }
        }
        let Some(RefOr::T(body)) = op.request_body.as_mut() else {
            continue;
        };
        let Some(RefOr::T(content)) = body.content.get_mut("application/json") else {
            continue;
        };
        let schema = match &content.schema {
            Some(RefOr::Ref(r)) => r.ref_location.rsplit('/').next().map(str::to_owned),
            _ => None,
        };
        for (name, text) in playground::EXAMPLES {
            if playground::endpoint_of(name) != Some(endpoint) {
                continue;
            }
            let Ok(value) = serde_json::from_str::<serde_json::Value>(text) else {
                continue;
            };
            let stem = name.strip_suffix(".json").unwrap_or(name);
            if let Some(s) = &schema {
                if !schema_examples.iter().any(|(n, _)| n == s) {
                    schema_examples.push((s.clone(), value.clone()));
                }
            }
            content.examples.insert(
                stem.to_string(),
                RefOr::T(
                    ExampleBuilder::new()
                        .summary(format!("examples/{name}"))
                        .value(Some(value))
                        .build(),
                ),
            );
        }
    }
    if let Some(components) = doc.components.as_mut() {
        for (name, example) in schema_examples {
            match components.schemas.get_mut(&name) {
                Some(RefOr::T(Schema::Object(o))) => o.example = Some(example),
                Some(RefOr::T(Schema::OneOf(o))) => o.example = Some(example),
                Some(RefOr::T(Schema::AllOf(o))) => o.example = Some(example),
                _ => {}
            }
        }
    }
    doc.servers = Some(vec![Server::builder()
        .url("http://127.0.0.1:8080")
        .description(Some("`tiptrack serve` on its default address"))
        .build()]);
    if let Some(components) = doc.components.as_mut() {
        inline_tagged_variants(&mut components.schemas);
    }
    doc
}

/// A serde enum `#[serde(tag = "kind")]` whose variant wraps a struct with `deny_unknown_fields`
/// comes out of utoipa as `allOf: [{$ref: Struct}, {properties: {kind}}]`, and `Struct`'s
/// `additionalProperties: false` then forbids `kind`: no request satisfies the branch (a
/// schema-driven client or fuzzer cannot build one). Such branches become the one object serde
/// actually reads: the struct's properties and `kind`, unknown fields still refused.
fn inline_tagged_variants(
    schemas: &mut std::collections::BTreeMap<
        String,
        utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>,
    >,
) {
    use utoipa::openapi::schema::{AdditionalProperties, Schema};
    use utoipa::openapi::RefOr;
    let closed = |name: &str| -> Option<utoipa::openapi::schema::Object> {
        match schemas.get(name)? {
            RefOr::T(Schema::Object(o))
                if matches!(
                    o.additional_properties.as_deref(),
                    Some(AdditionalProperties::FreeForm(false))
                ) =>
            {
                Some(o.clone())
            }
            _ => None,
        }
    };
    let mut replaced: Vec<(String, usize, utoipa::openapi::schema::Object)> = Vec::new();
    for (name, schema) in schemas.iter() {
        let RefOr::T(Schema::OneOf(one_of)) = schema else {
            continue;
        };
        for (i, branch) in one_of.items.iter().enumerate() {
            let RefOr::T(Schema::AllOf(all_of)) = branch else {
                continue;
            };
            let [RefOr::Ref(base), RefOr::T(Schema::Object(tag))] = all_of.items.as_slice() else {
                continue;
            };
            let Some(mut merged) = base.ref_location.rsplit('/').next().and_then(&closed) else {
                continue;
            };
            for (key, value) in &tag.properties {
                merged.properties.insert(key.clone(), value.clone());
            }
            merged.required.extend(tag.required.iter().cloned());
            if all_of.description.is_some() {
                merged.description = all_of.description.clone();
            }
            replaced.push((name.clone(), i, merged));
        }
    }
    for (name, i, merged) in replaced {
        if let Some(RefOr::T(Schema::OneOf(one_of))) = schemas.get_mut(&name) {
            one_of.items[i] = RefOr::T(Schema::Object(merged));
        }
    }
}

/// The endpoints whose responses carry the verdict headers (their `Endpoint::verdict`), for
/// the OpenAPI document.
const VERDICT_ENDPOINTS: &[&str] = &["crane/plan", "crane/shape", "feedforward"];

/// The verdict headers as the OpenAPI document describes them on a 200 answer.
fn verdict_header_docs() -> Vec<(
    String,
    utoipa::openapi::RefOr<utoipa::openapi::header::Header>,
)> {
    use utoipa::openapi::header::HeaderBuilder;
    [
        (WITHIN_LIMITS, "`true` or `false`: whether the verified result meets every limit of the request (`metrics.within_limits`)"),
        (MAX_TRACKING_ERROR, "The largest tracking error the verification measured (`metrics.max_tracking_error`; m, or the outputs' units for feedforward)"),
        (VIOLATIONS, "The limits missed, comma-separated field names of `limits`; absent when none"),
        (WARNINGS, "Warnings that do not fail the limits (`settings.warnings`: aliasing at the output step), `; `-separated; absent when none"),
    ]
    .into_iter()
    .map(|(name, text)| {
        let display = name
            .split('-')
            .map(|w| w[..1].to_ascii_uppercase() + &w[1..])
            .collect::<Vec<_>>()
            .join("-");
        (display, utoipa::openapi::RefOr::T(HeaderBuilder::new().description(Some(text)).build()))
    })
    .collect()
}
