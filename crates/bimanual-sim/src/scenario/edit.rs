//! A scenario with some keys set to other values, addressed by their dotted names
//! (`payload.mass_kg`, `simulation.grasp_offset_right_mm`, `payload.size_m[1]`): what a sweep
//! varies. The result is validated like a file, and its text is the file it amounts to.

use toml::{Table, Value};

use super::Scenario;
use crate::error::SimError;

/// Longest dotted name accepted (a name, not a document).
const MAX_KEY_LEN: usize = 256;
/// Most entries one value may have (a planner's waypoints fit; a mistake does not).
pub const MAX_VALUE_ITEMS: usize = 100_000;

/// One step of a dotted name: a table key, optionally followed by array indices.
struct Step<'a> {
    key: &'a str,
    indices: Vec<usize>,
}

/// `a.b[2].c` → steps `a`, `b` [2], `c`.
fn steps(name: &str) -> Result<Vec<Step<'_>>, String> {
    if name.is_empty() || name.len() > MAX_KEY_LEN {
        return Err(format!("expected a dotted key of 1 to {MAX_KEY_LEN} characters"));
    }
    name.split('.')
        .map(|part| {
            let (key, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
            if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(format!("{part:?} is not a key (letters, digits and _)"));
            }
            let mut indices = Vec::new();
            while !rest.is_empty() {
                let close = rest.find(']').filter(|_| rest.starts_with('['));
                let index = close.and_then(|c| rest[1..c].parse::<usize>().ok());
                match (close, index) {
                    (Some(c), Some(i)) => {
                        indices.push(i);
                        rest = &rest[c + 1..];
                    }
                    _ => return Err(format!("{part:?}: expected key[index], an index a whole number")),
                }
            }
            Ok(Step { key, indices })
        })
        .collect()
}

/// Sets `name` to `value` in `table`, creating missing tables on the way.
fn set(table: &mut Table, name: &str, value: Value) -> Result<(), String> {
    let steps = steps(name)?;
    let mut here = table;
    for (k, step) in steps.iter().enumerate() {
        let last = k + 1 == steps.len();
        if last && step.indices.is_empty() {
            here.insert(step.key.to_string(), value);
            return Ok(());
        }
        let prefix = || steps[..=k].iter().map(|s| s.key).collect::<Vec<_>>().join(".");
        let mut slot = here
            .entry(step.key.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        for (n, &i) in step.indices.iter().enumerate() {
            let Value::Array(items) = slot else {
                return Err(format!(
                    "{}: is not an array in the scenario, so it has no [{i}]",
                    prefix()
                ));
            };
            let len = items.len();
            slot = items
                .get_mut(i)
                .ok_or_else(|| format!("{}: has {len} entries, so it has no [{i}]", prefix()))?;
            if last && n + 1 == step.indices.len() {
                *slot = value;
                return Ok(());
            }
        }
        here = match slot {
            Value::Table(t) => t,
            _ => return Err(format!("{}: is a value, not a table", prefix())),
        };
    }
    Ok(())
}

/// A dotted name as errors show it: a name past [`MAX_KEY_LEN`] is cut, not repeated whole.
fn shown(name: &str) -> String {
    if name.len() <= MAX_KEY_LEN {
        return name.to_string();
    }
    let cut = (0..=64).rev().find(|&i| name.is_char_boundary(i)).unwrap_or(0);
    format!("{}… ({} bytes)", &name[..cut], name.len())
}

impl Scenario {
    /// This scenario with each dotted key set to its value, validated as a file would be.
    ///
    /// Errors name the key: a key the schema does not have, a value of the wrong type or out of
    /// range, or an index past an array's end are [`SimError::Scenario`] errors whose key is the
    /// dotted name. Comments of the original text are not kept.
    pub fn with_values(&self, values: &[(String, Value)]) -> Result<Scenario, SimError> {
        let source = &self.source_name;
        let mut table: Table = self
            .source_text
            .parse()
            .map_err(|e: toml::de::Error| SimError::scenario(source, "(whole file)", e.message().to_string()))?;
        let mut scenario = None;
        // One key at a time, so an error names the key that caused it.
        for (name, value) in values {
            set(&mut table, name, value.clone())
                .map_err(|problem| SimError::scenario(source, &shown(name), problem))?;
            let text = toml::to_string(&table).map_err(|e| SimError::scenario(source, &shown(name), e.to_string()))?;
            scenario = Some(Scenario::parse(&text, source).map_err(|e| match e {
                SimError::Scenario { problem, key, .. } => SimError::scenario(
                    source,
                    name,
                    // The position is in generated text; the schema's own key says more.
                    if key.starts_with("line ") || key == "(whole file)" || name.starts_with(key.as_str()) {
                        problem
                    } else {
                        format!("{key}: {problem}")
                    },
                ),
                other => other,
            })?);
        }
        Ok(scenario.unwrap_or_else(|| self.clone()))
    }
}

#[cfg(test)]
mod tests {
    use toml::Value;

    use crate::scenario::Scenario;

    fn with(values: &[(&str, Value)]) -> Result<Scenario, String> {
        let values: Vec<(String, Value)> = values.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
        Scenario::load("paper-rmrc")
            .unwrap()
            .with_values(&values)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn sets_existing_new_and_indexed_keys() {
        let s = with(&[
            ("payload.mass_kg", Value::Float(5.0)),
            ("control.velocity_kp_per_s", Value::Integer(20)),
            ("payload.size_m[1]", Value::Float(0.5)),
            (
                "simulation.grasp_offset_right_mm",
                Value::Array(vec![0.into(), 2.0.into(), 0.into()]),
            ),
            ("name", Value::String("varied".into())),
        ])
        .unwrap();
        assert_eq!(s.payload.mass_kg, 5.0);
        assert_eq!(s.gains.velocity_kp_per_s, 20.0);
        assert_eq!(s.payload.size_m.y, 0.5);
        assert_eq!(s.payload.size_m.x, 0.4);
        assert_eq!(s.grasp_offset_m[1].y, 2e-3);
        assert_eq!(s.name, "varied");
        // The text is the file it amounts to: it reads back to the same scenario.
        assert_eq!(Scenario::parse(&s.source_text, "paper-rmrc").unwrap(), s);
        // Nothing asked: the scenario itself.
        assert_eq!(with(&[]).unwrap(), Scenario::load("paper-rmrc").unwrap());
    }

    #[test]
    fn errors_name_the_dotted_key() {
        let e = with(&[("payload.mas_kg", Value::Float(5.0))]).unwrap_err();
        assert!(
            e.starts_with("paper-rmrc: payload.mas_kg: unknown field `mas_kg`"),
            "{e}"
        );
        let e = with(&[("payload.mass_kg", Value::Float(-1.0))]).unwrap_err();
        assert_eq!(e, "paper-rmrc: payload.mass_kg: must be positive, got -1");
        let e = with(&[("payload.mass_kg", Value::String("heavy".into()))]).unwrap_err();
        assert!(
            e.starts_with("paper-rmrc: payload.mass_kg: invalid type: string"),
            "{e}"
        );
        let e = with(&[("payload.size_m[3]", Value::Float(1.0))]).unwrap_err();
        assert_eq!(
            e,
            "paper-rmrc: payload.size_m[3]: payload.size_m: has 3 entries, so it has no [3]"
        );
        let e = with(&[("payload.mass_kg[0]", Value::Float(1.0))]).unwrap_err();
        assert!(e.contains("is not an array"), "{e}");
        let e = with(&[("payload.mass_kg.x", Value::Float(1.0))]).unwrap_err();
        assert!(e.contains("payload.mass_kg: is a value, not a table"), "{e}");
        for bad in [
            "",
            "payload..mass_kg",
            "payload.size_m[x]",
            "payload.size_m[1",
            "pay load",
        ] {
            let e = with(&[(bad, Value::Float(1.0))]).unwrap_err();
            assert!(e.starts_with(&format!("paper-rmrc: {bad}: ")), "{e}");
        }
        let long = "a".repeat(100_000);
        let e = with(&[(&long, Value::Float(1.0))]).unwrap_err();
        assert!(e.contains("dotted key of 1 to 256") && e.len() < 200, "{e}");
    }
}
