//! The model file: round trip, atomic save, and every way loading can fail — never half-loaded.

use terrain_features::backbone::{default_weights, Backbone, EfficientNetFeatures};
use terrain_learn::head::Head;
use terrain_learn::model::{default_classes, Model, ModelError};
use terrain_learn::novelty::Novelty;
use terrain_learn::training_samples::Samples;
use terrain_learn::Recipe;

fn tiny_model(bb: &dyn Backbone) -> Model {
    let d = bb.dim();
    let mut s = Samples { dim: d, ..Default::default() };
    for i in 0..200 {
        let class = 1 + (i % 2) as u8;
        s.features.extend((0..d).map(|j| ((i * 31 + j * 7) % 13) as f32 * 0.1 + class as f32));
        s.labels.push(class);
    }
    let head = Head::train(&s, None, &Default::default()).unwrap();
    let novelty = Novelty::fit(&s, &head);
    Model::new(bb, Recipe::Pixels, default_classes(), head, novelty, s.len())
}

#[test]
fn round_trip_and_failures() {
    let bb = EfficientNetFeatures::load(&default_weights()).unwrap();
    let m = tiny_model(&bb);
    let dir = std::env::temp_dir().join(format!("terrain_model_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("m.json");
    m.save(&p).unwrap();
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left, ["m.json"], "only the model, no temp file left behind");
    let back = Model::load(&p).unwrap();
    assert_eq!(back, m);
    back.check_backbone(&bb).unwrap();

    let bytes = std::fs::read(&p).unwrap();
    let truncated = Model::from_bytes(&bytes[..bytes.len() / 2], "half");
    assert!(matches!(truncated, Err(ModelError::Corrupt { .. })), "{truncated:?}");
    assert!(matches!(Model::from_bytes(b"{\"hello\": 1}", "other"), Err(ModelError::Corrupt { .. })));

    let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    v["version"] = 99.into();
    let err = Model::from_bytes(&serde_json::to_vec(&v).unwrap(), "future").unwrap_err();
    assert!(matches!(err, ModelError::Version { found: 99, .. }), "{err}");

    let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    v["head"]["weights"][0].as_array_mut().unwrap().pop();
    let err = Model::from_bytes(&serde_json::to_vec(&v).unwrap(), "short").unwrap_err().to_string();
    assert!(err.contains("head weights do not match"), "{err}");

    let mut other = m.clone();
    other.backbone.weights_sha256 = "0".repeat(64);
    let err = other.check_backbone(&bb).unwrap_err().to_string();
    assert!(err.starts_with("model was trained on backbone efficientnet-lite0 (weights sha256 0000"), "{err}");

    // A version 1 file (before recipes) is the paper's per-pixel recipe.
    let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    v["version"] = 1.into();
    v.as_object_mut().unwrap().remove("recipe");
    let old = Model::from_bytes(&serde_json::to_vec(&v).unwrap(), "v1").unwrap();
    assert_eq!((old.version, old.recipe.clone()), (1, Recipe::Pixels));
    // A regions recipe wants the head on its longer descriptors: this head's are too short.
    let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    v["recipe"] = serde_json::to_value(Recipe::default()).unwrap();
    let err = Model::from_bytes(&serde_json::to_vec(&v).unwrap(), "regions").unwrap_err().to_string();
    assert!(err.contains("head standardisation has 160 / 160 values for 169-dimensional features"), "{err}");
    // A recipe of nonsense values is refused.
    let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    let mut r = serde_json::to_value(Recipe::default()).unwrap();
    r["Regions"]["slic"]["segments"] = 0.into();
    v["recipe"] = r;
    let err = Model::from_bytes(&serde_json::to_vec(&v).unwrap(), "zero").unwrap_err().to_string();
    assert!(err.contains("superpixels out of range"), "{err}");
    // No classes at all.
    let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    v["head"]["classes"] = serde_json::json!([]);
    v["head"]["weights"] = serde_json::json!([]);
    v["head"]["bias"] = serde_json::json!([]);
    let err = Model::from_bytes(&serde_json::to_vec(&v).unwrap(), "none").unwrap_err().to_string();
    assert!(err.contains("head has no classes"), "{err}");

    // Well-formed nonsense (#39): a cost off the cost map's scale, one class id twice, id 0, id 255.
    for (what, classes, said) in [
        (
            "cost 255",
            serde_json::json!([{"id": 1, "name": "drivable", "cost": 0}, {"id": 2, "name": "obstacle", "cost": 255}]),
            "class 2 (\"obstacle\") has cost 255: costs run from 0 (free) to 100",
        ),
        (
            "a duplicate id",
            serde_json::json!([{"id": 1, "name": "drivable", "cost": 0}, {"id": 2, "name": "obstacle", "cost": 100}, {"id": 2, "name": "mud", "cost": 0}]),
            "class id 2 appears twice",
        ),
        (
            "id 0",
            serde_json::json!([{"id": 0, "name": "none", "cost": 0}, {"id": 1, "name": "drivable", "cost": 0}, {"id": 2, "name": "obstacle", "cost": 100}]),
            "class \"none\" has id 0",
        ),
        (
            "id 255",
            serde_json::json!([{"id": 1, "name": "drivable", "cost": 0}, {"id": 2, "name": "obstacle", "cost": 100}, {"id": 255, "name": "other", "cost": 100}]),
            "class \"other\" has id 255, which label images keep for untaught pixels",
        ),
    ] {
        let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        v["classes"] = classes;
        let err = Model::from_bytes(&serde_json::to_vec(&v).unwrap(), what).unwrap_err();
        assert!(matches!(err, ModelError::Corrupt { .. }) && err.to_string().contains(said), "{what}: {err}");
    }
    let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    v["head"]["classes"] = serde_json::json!([2, 2]);
    let err = Model::from_bytes(&serde_json::to_vec(&v).unwrap(), "head twice").unwrap_err().to_string();
    assert!(err.contains("head class 2 appears twice"), "{err}");

    // Self-consistent but for other features: a 4-value head on a backbone that gives 160.
    let mut small = m.clone();
    small.backbone.dim = 4;
    small.head.mean.truncate(4);
    small.head.std.truncate(4);
    small.head.weights.iter_mut().for_each(|w| w.truncate(4));
    small.novelty.prototypes.iter_mut().for_each(|p| p.truncate(4));
    let back = Model::from_bytes(&small.to_bytes(), "small").unwrap();
    let err = back.check_backbone(&bb).unwrap_err().to_string();
    assert!(
        err.contains("4 features every 4 px), but the loaded backbone is efficientnet-lite0")
            && err.contains("160 features"),
        "{err}"
    );

    let missing = Model::load(&dir.join("nope.json")).unwrap_err();
    assert!(matches!(missing, ModelError::Io { .. }));
    std::fs::remove_dir_all(&dir).ok();
}
