//! Sharded robustness studies (issue 10): shards computed apart merge to exactly the statistics
//! of the study computed in one piece.

use serde_json::{json, Value};

use crate::support::post;

fn example(name: &str) -> Value {
    let text =
        std::fs::read_to_string(format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[tokio::test]
async fn a_study_sharded_in_three_merges_to_exactly_the_unsharded_statistics() {
    let base = example("feedforward-robustness-arm-30deg.json");
    let whole = post("/v1/feedforward/robustness", &base).await;
    assert_eq!(whole.status, 200, "{}", whole.body);
    let whole = whole.json()["study"].clone();
    let mut rms = Vec::new();
    let mut shards = Vec::new();
    for index in 0..3 {
        let mut body = base.clone();
        body["study"]["shard"] = json!({"index": index, "count": 3});
        let r = post("/v1/feedforward/robustness", &body).await;
        assert_eq!(r.status, 200, "{}", r.body);
        let study = r.json()["study"].clone();
        assert_eq!(study["first_run"], json!(rms.len()));
        rms.extend(study["rms_errors"].as_array().unwrap().iter().cloned());
        shards.push(study["statistics"].clone());
    }
    // Every run draws from its own seed: the shards' runs are the whole study's, one for one.
    assert_eq!(Value::from(rms), whole["rms_errors"]);
    // Merged in another order, in two steps, the statistics are the whole study's exactly.
    let first = post(
        "/v1/feedforward/robustness/merge",
        &json!({"shards": [shards[2], shards[0]]}),
    )
    .await;
    assert_eq!(first.status, 200, "{}", first.body);
    assert_eq!(first.json()["complete"], false);
    assert_eq!(first.json()["missing_shards"], json!([1]));
    let merged = post(
        "/v1/feedforward/robustness/merge",
        &json!({"shards": [first.json()["statistics"], shards[1]]}),
    )
    .await;
    assert_eq!(merged.status, 200, "{}", merged.body);
    let merged = merged.json();
    assert_eq!(merged["complete"], true);
    let mut expected = whole["statistics"].clone();
    expected["shard_count"] = json!(3);
    expected["shards"] = json!([0, 1, 2]);
    assert_eq!(merged["statistics"], expected);
    assert_eq!(merged["statistics"]["runs"], json!(200));
    // The mean is the study's mean (to the fixed point's resolution).
    let mean = merged["statistics"]["mean"].as_f64().unwrap();
    let direct = whole["mean_rms_error"].as_f64().unwrap();
    assert!((mean / direct - 1.0).abs() < 1e-12, "{mean} {direct}");
    // A shard given twice is refused at its entry.
    let twice = post(
        "/v1/feedforward/robustness/merge",
        &json!({"shards": [shards[0], shards[0]]}),
    )
    .await;
    assert_eq!(twice.status, 422);
    assert_eq!(twice.pointers(), ["/shards/1/shards"]);
    // A shard outside the study is refused at the field.
    let mut bad = base.clone();
    bad["study"]["shard"] = json!({"index": 3, "count": 3});
    let r = post("/v1/feedforward/robustness", &bad).await;
    assert_eq!(r.status, 422);
    assert_eq!(r.pointers(), ["/study/shard/index"]);
}
