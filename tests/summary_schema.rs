//! `results/summary.json` against the JSON Schema `pipeline schema`
//! derives from the stages' summary types: the shipped study's file
//! conforms, keys and types, so the documented layout and the written one
//! cannot drift apart unnoticed.

mod common;

use common::Project;
use serde_json::Value;

/// Where `value` breaks `schema` (`defs` the schema's `$defs`), as a JSON
/// path and a reason. Objects are taken as closed: a key the types do not
/// declare is drift too. Covers what schemars writes: `$ref`, `anyOf`,
/// `oneOf`, `type`, `properties`, `required`, `items`, `prefixItems`,
/// `enum`, `const`, `minimum`.
fn violations(value: &Value, schema: &Value, defs: &Value, at: &str, out: &mut Vec<String>) {
    if let Some(r) = schema["$ref"].as_str() {
        let name = r.trim_start_matches("#/$defs/");
        return violations(value, &defs[name], defs, at, out);
    }
    for key in ["anyOf", "oneOf"] {
        if let Some(options) = schema[key].as_array() {
            // An `Option` is its type or null: where the value is not null,
            // the reasons are the type's own.
            let typed: Vec<&Value> = options.iter().filter(|s| s["type"] != "null").collect();
            if let [only] = typed[..]
                && !value.is_null()
            {
                return violations(value, only, defs, at, out);
            }
            let fits = options.iter().any(|s| {
                let mut v = Vec::new();
                violations(value, s, defs, at, &mut v);
                v.is_empty()
            });
            if !fits {
                out.push(format!("{at}: {value} fits none of the {key} options"));
            }
            return;
        }
    }
    if let Some(t) = schema.get("type") {
        let types: Vec<&str> = match t {
            Value::String(s) => vec![s.as_str()],
            Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
            _ => vec![],
        };
        let fits = |t: &str| match t {
            "null" => value.is_null(),
            "boolean" => value.is_boolean(),
            "integer" => value.is_i64() || value.is_u64(),
            "number" => value.is_number(),
            "string" => value.is_string(),
            "array" => value.is_array(),
            "object" => value.is_object(),
            _ => false,
        };
        if !types.iter().any(|t| fits(t)) {
            out.push(format!("{at}: {value} is not of type {t}"));
            return;
        }
    }
    if let Some(allowed) = schema["enum"].as_array()
        && !allowed.contains(value)
    {
        out.push(format!("{at}: {value} is not one of {allowed:?}"));
    }
    if let Some(c) = schema.get("const")
        && c != value
    {
        out.push(format!("{at}: {value} is not {c}"));
    }
    if let (Some(min), Some(v)) = (schema["minimum"].as_f64(), value.as_f64())
        && v < min
    {
        out.push(format!("{at}: {v} is below {min}"));
    }
    if let Value::Object(map) = value {
        let declared = schema["properties"].as_object();
        for name in schema["required"].as_array().into_iter().flatten() {
            let name = name.as_str().unwrap_or_default();
            if !map.contains_key(name) {
                out.push(format!("{at}: the required key `{name}` is missing"));
            }
        }
        for (k, v) in map {
            match declared.and_then(|d| d.get(k)) {
                Some(s) => violations(v, s, defs, &format!("{at}.{k}"), out),
                None => out.push(format!("{at}: the key `{k}` is not in the schema")),
            }
        }
    }
    if let Value::Array(items) = value {
        let tuple = schema["prefixItems"].as_array();
        for (i, v) in items.iter().enumerate() {
            let s = match tuple {
                Some(t) => t.get(i).unwrap_or(&Value::Null),
                None => &schema["items"],
            };
            if !s.is_null() {
                violations(v, s, defs, &format!("{at}[{i}]"), out);
            }
        }
    }
}

fn check(value: &Value, schema: &Value) -> Vec<String> {
    let mut out = Vec::new();
    violations(value, schema, &schema["$defs"], "summary", &mut out);
    out
}

#[test]
fn the_shipped_studys_summary_conforms_to_the_schema_of_its_types() {
    let p = Project::new();
    p.ok(&["run", "all"]);
    let schema: Value = serde_json::from_str(&p.ok(&["schema"])).unwrap();
    let summary: Value = serde_json::from_str(&p.read("results/summary.json")).unwrap();
    assert_eq!(check(&summary, &schema), Vec::<String>::new());
    for stage in [
        "fem",
        "modal",
        "frf",
        "modal_id",
        "damping",
        "correlation",
        "model",
        "gains",
        "dynamic",
        "validate",
    ] {
        assert!(
            summary.get(stage).is_some(),
            "`{stage}` missing from the summary"
        );
    }

    // The check can fail: a renamed key, a key no type declares, a wrong
    // type are each caught.
    let mut renamed = summary.clone();
    let model = renamed["model"].as_object_mut().unwrap();
    let scale = model.remove("loop_scale").unwrap();
    model.insert("scale".into(), scale);
    let found = check(&renamed, &schema);
    assert!(
        found.iter().any(|v| v.contains("`loop_scale` is missing"))
            && found
                .iter()
                .any(|v| v.contains("`scale` is not in the schema")),
        "{found:?}"
    );
    let mut retyped = summary.clone();
    retyped["modal"]["omega_rad_s"] = "72.5".into();
    let found = check(&retyped, &schema);
    assert!(
        found
            .iter()
            .any(|v| v.starts_with("summary.modal.omega_rad_s")),
        "{found:?}"
    );
}

#[test]
fn a_switched_off_comparison_conforms_too() {
    let p = Project::new();
    p.edit_config("[dynamic]\nenabled = true", "[dynamic]\nenabled = false");
    p.ok(&["run", "all"]);
    let schema: Value = serde_json::from_str(&p.ok(&["schema"])).unwrap();
    let summary: Value = serde_json::from_str(&p.read("results/summary.json")).unwrap();
    assert_eq!(summary["dynamic"], serde_json::json!({ "enabled": false }));
    assert_eq!(check(&summary, &schema), Vec::<String>::new());
}

#[test]
fn a_design_without_lab_data_conforms_too() {
    let p = Project::new();
    p.ok(&["--config", "configs/assumed_damping.toml", "run", "all"]);
    let schema: Value = serde_json::from_str(&p.ok(&["schema"])).unwrap();
    let summary: Value = serde_json::from_str(&p.read("results/summary.json")).unwrap();
    assert_eq!(summary["damping"], serde_json::json!({ "fitted": false }));
    assert_eq!(check(&summary, &schema), Vec::<String>::new());
}
